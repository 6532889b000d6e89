// shot: not written yet
