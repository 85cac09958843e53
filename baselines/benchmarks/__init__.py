"""The benchmark suites behind `scripts/benchmark.py`, one module per suite: `engines` (step rates, PyBullet against
MuJoCo), `batched` (the vector env), `policies` (the laws' and agents' cost per step, a commit against this tree),
`ik_suite` (position and pose IK), `peers`, `scale` (Ray) and `report` (the full run's tables); `timing` holds what
they share. They print figures and ratios, never assert a time; nothing in the project imports them but the
command line.
"""
