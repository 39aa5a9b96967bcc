"""``egomocap batch``: many clips on one machine or a Ray cluster (docs/batch.md).

:mod:`.clips` turns inputs and manifests into clips, :mod:`.worker` runs one clip in a Ray task,
:mod:`.runner` decides and schedules, :mod:`.summary` writes batch.csv and batch.html.
"""
