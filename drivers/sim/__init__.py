"""MuJoCo simulated canopy (docs/design.md §7).

Modules: :mod:`.layout` (a layout as plain data), :mod:`.generator` (seeded layouts), :mod:`.canopies`
(the distributions demonstration canopies are drawn from),
:mod:`.presets` (the named layouts and their variants), :mod:`.home` (the observation pose),
:mod:`.view` (the home camera's pinhole view, for the generator), :mod:`.assembly` (the MuJoCo model
of a layout), :mod:`.world` (the running world), :mod:`.render` (RGB-D and segmentation),
:mod:`.groundtruth` (the annotations), :mod:`.devices` (the sim drivers) and :mod:`.profile`
(building them). The arm is :mod:`harvest_bt.motion`'s description (``harvest_bt/arms/``).
"""
