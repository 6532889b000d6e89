// rig: not written yet
