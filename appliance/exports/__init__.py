"""What a shot is exported as, from its shot file alone: ``tracks.csv`` (``tracks_csv``), the
trajectory picture as SVG or PNG (``picture``) and the overlay video (``overlay``). Used by
``molt track``, ``molt export`` and the HTTP export routes."""
