// snap: not written yet
