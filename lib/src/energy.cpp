// energy: not written yet
