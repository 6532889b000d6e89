// pretrack: not written yet
