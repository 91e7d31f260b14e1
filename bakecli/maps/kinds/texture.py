"""texture.py: a texture of the high-poly transferred onto the low-poly's UVs.

Each sample reads the high-poly's colour texture at its hit (hightextures.py): the hit
triangle's corner UVs interpolated with Embree's barycentrics, the texture looked up
there as its sampler reads it (bilinear and repeating by default; a glTF sampler's wraps
and NEAREST, KHR_texture_transform, MTL -clamp / -s / -o: mesh/textures.py's
`Sampler`), in linear light: an sRGB texture (8/16-bit,
the colour textures' encoding) is decoded on load, a float one (EXR) taken as linear. The
texture is each face's material's base colour (glTF baseColorTexture, OBJ map_Kd, FBX
base / diffuse colour, USD UsdPreviewSurface diffuseColor), or
``--texture FILE``. A texel holds the mean of its samples. Stored as colour
(codecs.COLOR): PNG sRGB again (sRGB in, sRGB out: ``bakecli:colorspace`` "sRGB"), EXR
linear; the file records the textures read (``bakecli:texture_source``). Background
(0, 0, 0).
"""

from ..codecs import COLOR
from ..kind import MEAN, TEXTURE, MapKind

KIND = MapKind(
    name="texture", file_name="texture", order=130,
    summary="the high-poly's colour texture at the hit (glTF baseColorTexture, OBJ "
            "map_Kd, FBX and USD base colour, or --texture), read as its sampler reads "
            "it; sRGB in, sRGB out",
    channels=3, codec=COLOR, background=(0.0, 0.0, 0.0), sample=TEXTURE, combine=MEAN,
    records=("reach",), units="the high-poly's texture colour",
    definition="mean over the texel's samples, in linear light, of the high-poly's colour "
               "texture at the UV interpolated at each sample's hit, read as "
               "bakecli:texture_filter says (bilinear and repeating by default)")
