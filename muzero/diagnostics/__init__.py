"""`muzero diagnose RUN_DIR`: probes of a run's model on the positions and games it played.

One module per report: `value_bias` (the stored values against the returns that followed),
`q_spread` (how far apart the model's one-step Q of the actions lie) and `fatal_actions` (whether
that Q ranks the moves that end a MinAtar episode below the safe ones); `one_step` computes the
one-step Q they share, and `command` is the command line.
"""
