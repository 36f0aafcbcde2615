"""Multi-depth-sensor human state estimation (Ragaglia et al. section 4, Algorithm 3).

Modules: :mod:`.measurement` (SkeletonFrame, input validation), :mod:`.validity` (confidence
rule, eq. 58), :mod:`.gating` (chi-square outlier gate), :mod:`.kalman` (the block-structured
linear Kalman filter, eqs. 42-58), :mod:`.saturation` (bounded estimate, eqs. 59-65),
:mod:`.bounds` (HumanEstimate output and error bounds), :mod:`.tracker` (several sensors and
people), :mod:`.kalman_compiled` (the C++ twin of :mod:`.kalman`'s predict/update). Import the pieces from their modules; this package imports nothing eagerly.
"""
