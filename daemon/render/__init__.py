"""``motiond render``: pictures of a clip, a plan or a recording without a display.

* :mod:`.motion` — what is drawn: the motion sampled in time, every frame by forward kinematics;
* :mod:`.picture` — PNG (one time, or a strip of key frames with the joint plots) and animated
  GIF, drawn with matplotlib (Agg, mplot3d) and Pillow — the ``render`` extra;
* :mod:`.page` — one self-contained HTML file: a 3-D replay (three.js) with play, pause and
  scrub, and the joint plots (uPlot), both inlined from the dashboard's vendored copies.

docs/render.md says how to use it.
"""
