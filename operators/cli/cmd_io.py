# SPDX-License-Identifier: GPL-3.0-or-later
"""Sub-commands ``export`` (the dataset export of every patch, pair set,
pose and metric: contact_edit.export_dataset), ``import-dataset`` (its
inverse: contact_edit.import_dataset) and ``import-contacts`` (a contact map
as patches: contact_edit.import_contact_map).  The operators do the work;
their JSON reports are the results."""
import math
import os

from .app import UsageError, command
from .session import find_object, run_operator

SOURCES = {"color": "COLOR_ATTRIBUTE", "float": "FLOAT_ATTRIBUTE", "image": "IMAGE", "file": "FILE"}


def _export_args(p):
    p.add_argument("--dataset", required=True, metavar="PATH",
                   help="where to write the dataset (.json / .npz added to the name)")
    p.add_argument("--objects", default="", metavar="A,B",
                   help="comma-separated mesh objects (default: every object with patches)")
    p.add_argument("--format", default="both", choices=["json", "npz", "both"], type=str.lower)
    p.add_argument("--no-poses", action="store_true", help="do not export the hands' poses")


@command("export", "export patches, pairs, poses and metrics as a dataset (JSON / .npz)",
         arguments=_export_args)
def export(args):
    """Write every stored patch (model parameters and reconstructed points),
    pair set (with its contact distance), hand pose and metric of the objects
    to a dataset file; the format is docs/format.md.  The .blend is not changed."""
    for n in [s.strip() for s in args.objects.split(",") if s.strip()]:
        find_object(n, "MESH", "object to export")
    return run_operator("export_dataset", objects=args.objects, filepath=os.path.abspath(args.dataset),
                        format=args.format.upper(), poses=not args.no_poses)


def _import_dataset_args(p):
    p.add_argument("--dataset", required=True, metavar="FILE", help="a .json or .npz dataset export")
    p.add_argument("--objects", default="", metavar="A,B", help="only these objects (default: all in the file)")
    p.add_argument("--add", action="store_true", help="keep the objects' own patches (default: replace them)")
    p.add_argument("--poses", action="store_true", help="also pose the hands as exported")


@command("import-dataset", "re-create patches and pairs from a dataset export", arguments=_import_dataset_args,
         writes=True)
def import_dataset(args):
    """Re-create the patches, pairs and groups of a dataset export on the
    objects of the same names (their meshes must match the export's)."""
    if not os.path.isfile(args.dataset):
        raise UsageError(f"--dataset {args.dataset}: no such file")
    return run_operator("import_dataset", filepath=os.path.abspath(args.dataset), objects=args.objects,
                        replace=not args.add, apply_poses=args.poses)


def _import_args(p):
    p.add_argument("--object", required=True, help="the mesh object the map is on (the object or the hand)")
    p.add_argument("--source", default="color", choices=sorted(SOURCES), type=str.lower,
                   help="color / float attribute, image texture over the UVs, or a per-vertex file")
    p.add_argument("--attribute", default="", help="attribute name (default: the active colour attribute)")
    p.add_argument("--image", default="", help="image datablock name or image file (--source image)")
    p.add_argument("--uv-map", default="", help="UV map (default: the active one)")
    p.add_argument("--map-file", default="", metavar="FILE", help=".npy / .npz / .ply values (--source file)")
    p.add_argument("--key", default="", help="array (.npz) or vertex property (.ply) name")
    p.add_argument("--channel", type=int, default=-1, help="colour channel 0-3 (default: mean of R, G, B)")
    p.add_argument("--threshold", type=float, default=0.5, help="contact where the value reaches this")
    p.add_argument("--min-area", type=float, default=0.0, help="drop regions smaller than this (world units²)")
    p.add_argument("--model", default="ae", choices=["ae", "boundary"], type=str.lower,
                   help="ae: store AE patches; boundary: report each region's Boundary patch only")
    p.add_argument("--name", default="Contact", help="patch name (regions after the first get .001, ...)")


@command("import-contacts", "make contact patches from a contact map (colours, attribute, texture, file)",
         arguments=_import_args, writes=True)
def import_contacts(args):
    """Threshold a contact map into connected regions and store one AE patch
    (default axis) per region on the object; the result lists the regions,
    their areas and the patch names."""
    find_object(args.object, "MESH", "object with the contact map")
    if args.source == "file":
        if not args.map_file:
            raise UsageError("--source file needs --map-file FILE")
        if not os.path.isfile(args.map_file):
            raise UsageError(f"--map-file {args.map_file}: no such file")
    if args.source == "image" and not args.image:
        raise UsageError("--source image needs --image NAME_OR_FILE")
    if not math.isfinite(args.threshold):
        raise UsageError(f"--threshold must be a finite number, got {args.threshold}")
    if not -1 <= args.channel <= 3:
        raise UsageError(f"--channel must be -1 to 3, got {args.channel}")
    if not (math.isfinite(args.min_area) and args.min_area >= 0):
        raise UsageError(f"--min-area must not be negative, got {args.min_area}")
    image = args.image
    if image and os.path.isfile(image):
        image = os.path.abspath(image)
    return run_operator("import_contact_map", object=args.object, source=SOURCES[args.source],
                        attribute=args.attribute, image=image, uv_map=args.uv_map,
                        filepath=os.path.abspath(args.map_file) if args.map_file else "", key=args.key,
                        channel=args.channel, threshold=args.threshold, min_area=args.min_area,
                        model=args.model.upper(), name=args.name)
