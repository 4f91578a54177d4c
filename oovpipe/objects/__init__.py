"""Known objects: 3D keypoints plus a mesh to render and draw.

Built-ins are TOML files in ``oovpipe/objects/data``. A user object is a TOML file with
``name``, ``[keypoints] names/points`` and either ``[[parts]]`` boxes or ``mesh = "file.obj"``
(OBJ/PLY/GLB or ViSP's ``.cao``, metres, relative to the TOML file; ``oovpipe.objects.cao``). A part's ``texture`` is a procedural material
(``wood``, ...), a picture file (PNG/JPEG, relative to the TOML file) or a generated pattern
(``chessboard:10x7``) on the faces ``texture_faces`` (default all) over ``texture_extent`` [w, h]
metres centred on each face (default the whole face); a mesh's UV texture (OBJ+MTL, GLB) is read too.

The parts: ``objects/model.py`` (``ObjectModel``, ``Mesh``), ``objects/mesh.py`` (boxes, textures,
mesh files), ``objects/cao.py`` (ViSP's models), ``objects/parse.py`` (the TOML format, the built-ins).
"""

from oovpipe.objects.model import BOX_FACES, MAX_COORD_M, TEXTURES, Mesh, ObjectModel
from oovpipe.objects.parse import BUILTINS, KNOWN_KEYS, load_object, object_file, parse_object

__all__ = ["BOX_FACES", "BUILTINS", "KNOWN_KEYS", "MAX_COORD_M", "TEXTURES", "Mesh", "ObjectModel", "load_object",
           "object_file", "parse_object"]
