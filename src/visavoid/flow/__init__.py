"""The optical-flow obstacle avoider (the optical-flow paper): everything of it in one place.

- `optical_flow`: sparse Lucas-Kanade (or DIS) flow of the two cameras, the 1536 features;
- `vff`: the laser virtual-force-field navigator, the expert whose headings are the labels;
- `samples`: flow samples collected while the expert (or a network, for aggregation) drives;
- `nnoa`: the 1536-8-31 network trained with RPROP (a scikit-learn estimator);
- `policy`: the `nnoa` policy and its typed config (`NNOAPolicyConfig`);
- `balance`: the `flow-balance` baseline, the classical flow-balance steering on the same
  pipeline (`FlowBalancePolicy`, `FlowBalanceConfig`);
- `metrics`: the recovery network's scores and the training curve (`train nnoa`);
- `weights`: the paper's Section 7 analysis of the trained weights.
"""
