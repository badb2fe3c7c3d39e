"""The browser dashboard's files (package data): ``index.html``, ``dashboard.js``, ``dashboard.css``
and the vendored libraries in ``vendor/`` (three.js, urdf-loader, uPlot; see ``vendor/README.md``).

No Python here: :mod:`motiond.daemon.api.dashboard` serves these files at ``/dashboard/``.
"""
