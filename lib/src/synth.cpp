// synth: not written yet
