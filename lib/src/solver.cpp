// solver: not written yet
