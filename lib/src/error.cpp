// error: not written yet
