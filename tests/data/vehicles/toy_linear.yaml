# A decoupled linear vehicle for closed-form tests: M = m I, D = d I (n = D nu).
model_form: linear
name: toy_linear
description: "decoupled linear test vehicle: M = 2 I, D = 3 I (closed-form sups)"
sources: [{key: test, citation: "auvsym test data (no physical vehicle)"}]
M: [[2, 0, 0, 0, 0, 0], [0, 2, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
    [0, 0, 0, 2, 0, 0], [0, 0, 0, 0, 2, 0], [0, 0, 0, 0, 0, 2]]
D: [[3, 0, 0, 0, 0, 0], [0, 3, 0, 0, 0, 0], [0, 0, 3, 0, 0, 0],
    [0, 0, 0, 3, 0, 0], [0, 0, 0, 0, 3, 0], [0, 0, 0, 0, 0, 3]]
