//! PPO (tch), the in-process trainer and evaluation
