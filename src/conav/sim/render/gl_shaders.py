"""GLSL programs of :class:`conav.sim.render.gl.GLRenderer`: plain-coloured faces and textured faces.

Both write the same three attachments (rgb as unsigned bytes, metric z-depth, instance id) and apply the
shading rule of :mod:`conav.sim.render.base` in integer arithmetic, so that frames equal the Embree ray
caster's. The colour attachment is an integer one (RGBA8UI): llvmpipe writes the bytes as they are,
without a float conversion per pixel (about 5 % of a 640 x 480 frame; the same bytes).
"""

FLAT_VERTEX = """
#version 330
uniform mat4 world_to_cam;
uniform mat4 proj;
in vec3 in_pos;
in int in_inst;
in uint in_col;
out float v_z;
flat out int v_inst;
flat out uint v_col;
void main() {
    vec4 pc = world_to_cam * vec4(in_pos, 1.0);
    v_z = pc.z;
    v_inst = in_inst;
    v_col = in_col;
    gl_Position = proj * pc;
}
"""

FLAT_FRAGMENT = """
#version 330
uniform float min_depth;
uniform float max_depth;
uniform float falloff;
in float v_z;
flat in int v_inst;
flat in uint v_col;
layout(location = 0) out uvec4 out_rgb;
layout(location = 1) out float out_depth;
layout(location = 2) out int out_inst;
void main() {
    float z = v_z;
    out_depth = (z < min_depth || z > max_depth) ? 0.0 : z;
    out_inst = v_inst;
    // the Embree backend's fixed-point falloff: base * floor(256 / (1 + falloff * z)) >> 8
    uint f = uint(256.0 / (z * falloff + 1.0));
    uvec3 base = uvec3(v_col & 255u, (v_col >> 8) & 255u, (v_col >> 16) & 255u);
    out_rgb = uvec4((base * f) >> 8u, 255u);
}
"""


TEXTURED_VERTEX = """
#version 330
uniform mat4 world_to_cam;
uniform mat4 proj;
in vec3 in_pos;
in int in_inst;
in vec2 in_uv;
in uint in_shade;
out float v_z;
out vec2 v_uv;
flat out int v_inst;
flat out uint v_shade;
void main() {
    vec4 pc = world_to_cam * vec4(in_pos, 1.0);
    v_z = pc.z;
    v_uv = in_uv;
    v_inst = in_inst;
    v_shade = in_shade;
    gl_Position = proj * pc;
}
"""

TEXTURED_FRAGMENT = """
#version 330
uniform float min_depth;
uniform float max_depth;
uniform float falloff;
uniform usampler2D tex;
in float v_z;
in vec2 v_uv;
flat in int v_inst;
flat in uint v_shade;
layout(location = 0) out uvec4 out_rgb;
layout(location = 1) out float out_depth;
layout(location = 2) out int out_inst;
void main() {
    float z = v_z;
    out_depth = (z < min_depth || z > max_depth) ? 0.0 : z;
    out_inst = v_inst;
    // nearest texel, wrapping: column floor(fract(u) * W), row floor(fract(v) * H)
    ivec2 size = textureSize(tex, 0);
    ivec2 ij = min(ivec2(fract(v_uv) * vec2(size)), size - ivec2(1));
    uvec3 base = (texelFetch(tex, ij, 0).rgb * v_shade) >> 8u;
    uint f = uint(256.0 / (z * falloff + 1.0));
    out_rgb = uvec4((base * f) >> 8u, 255u);
}
"""
