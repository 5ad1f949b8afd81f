# Cohort studies drive the same stages many times (no open issue yet).
