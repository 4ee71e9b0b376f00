//! One module per command; `tradeoff` and `optimum` under a spec live with the robustness flags,
//! in `crate::robust`.

pub(crate) mod evaluate;
pub(crate) mod identify;
pub(crate) mod margins;
pub(crate) mod optimum;
pub(crate) mod rules;
pub(crate) mod tune;
