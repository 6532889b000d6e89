// sequence: not written yet
