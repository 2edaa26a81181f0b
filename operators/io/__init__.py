# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact data in and out of the .blend (thesis §8.2, §9.1): contact maps
(colours, attributes, textures, files) as patches (``contact_maps``), and
the dataset export / import of every patch, pair, pose and metric
(``dataset``; the format is docs/format.md)."""
from . import contact_maps, dataset

modules = (contact_maps, dataset)
