// render: not written yet
