// svg: not written yet
