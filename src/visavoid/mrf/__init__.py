"""The single-image avoider (the MRF paper): everything of it in one place.

- `filter_bank`: the texture features of each image cell;
- `region_mrf`: L1 logistic regression per class and the Ising MRF over the cells
  (`belief_propagation`: loopy BP and the paper's own update; `spiking`: the spiking
  network), as scikit-learn estimators;
- `images`: rendered and CamVid-layout labelled images;
- `metrics`: Table I's precision and recall;
- `policy`: the `mrf` policy (obstacle maps -> the first safe manoeuvre) and its config;
- `spiking_plots`: the spiking network's figures.
"""
