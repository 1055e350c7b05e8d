//! Intrinsic-reward modules: RND and decomposed RND (tch)
