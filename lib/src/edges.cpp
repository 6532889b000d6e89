// edges: not written yet
