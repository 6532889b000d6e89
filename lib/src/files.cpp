// files: not written yet
