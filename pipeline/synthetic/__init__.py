"""Synthetic footage with exact ground truth, the test bed of every stage.

* :mod:`pipeline.synthetic.render` — a trial's motion from the linkage model, drawn frame by
  frame through a camera and a sensor, encoded with its truth; checkerboards;
* :mod:`pipeline.synthetic.scenes` — the scene matrix: seeded variety of looks, judged against
  the truth;
* :mod:`pipeline.synthetic.samples` — the shipped sample clips;
* :mod:`pipeline.synthetic.footage` — small rendered trials held in memory, shared by the
  tests and the benchmarks.
"""
