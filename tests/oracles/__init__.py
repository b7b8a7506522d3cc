"""Second implementations of the plants' physics, kept only to test the one the plants run.

Each oracle is a plain transcription of the spec's formulas (numpy, no shared code with
`ucm_dynamics`); the tests compare the runtime kernels with them to round-off (not bit for
bit: compiled and numpy rounding may differ by CPU).
"""
