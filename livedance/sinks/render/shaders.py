"""GLSL 3.30 sources of the avatar renderer (see :mod:`livedance.sinks.render.renderer`).

Every vertex shader multiplies ``gl_Position.y`` by ``u_flip`` (−1 off-screen, so that
``glReadPixels`` returns rows top-down and no CPU flip is needed; +1 on a window).
Lighting is done in linear RGB and tone-mapped + gamma-encoded at the end of each fragment
shader.
"""

# Shared lighting / shadow code, pasted into the fragment shaders.
_COMMON = """
uniform vec3 u_eye;
uniform vec3 u_key_dir;     // towards the key light (unit)
uniform vec3 u_fill_dir;
uniform vec3 u_rim_dir;
uniform vec3 u_key_col;
uniform vec3 u_fill_col;
uniform vec3 u_rim_col;
uniform vec3 u_sky;
uniform vec3 u_ground;
uniform vec3 u_fog_col;     // sRGB colour of the horizon
uniform vec3 u_target;      // what the camera looks at (world)
uniform float u_fog_near;
uniform float u_fog_far;

vec3 finish(vec3 lin, vec3 wpos) {
    // tone-map (gentle highlight roll-off), gamma 2.0, then fog towards the horizon colour
    vec3 c = sqrt(clamp(lin / (1.0 + 0.2 * lin), 0.0, 1.0));
    float d = length(wpos.xz - u_target.xz);
    return mix(c, u_fog_col, smoothstep(u_fog_near, u_fog_far, d));
}
"""

MESH_VS = """
#version 330
uniform mat4 u_vp;
uniform float u_flip;
in vec3 in_p;        // point of the unit sphere
in float in_e;       // 0: hemisphere at end a, 1: at end b
in vec3 i_a;
in vec3 i_b;
in vec3 i_ra;        // radii at a: (across "side", along the axis, across "front")
in vec3 i_rb;
in vec3 i_sa;        // "side" direction hints at a and b (0 = any)
in vec3 i_sb;
in vec3 i_col;
out vec3 v_pos;
out vec3 v_n;
out vec3 v_col;
void main() {
    vec3 d = i_b - i_a;
    float len = length(d);
    vec3 ax = len > 1e-6 ? d / len : vec3(0.0, 1.0, 0.0);
    vec3 s = mix(i_sa, i_sb, in_e);
    s -= ax * dot(s, ax);
    if (dot(s, s) < 1e-10) {
        vec3 h = abs(ax.y) < 0.9 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
        s = cross(h, ax);
    }
    s = normalize(s);
    vec3 f = cross(s, ax);
    vec3 r = mix(i_ra, i_rb, in_e);
    vec3 c = mix(i_a, i_b, in_e);
    vec3 w = c + s * (in_p.x * r.x) + ax * (in_p.y * r.y) + f * (in_p.z * r.z);
    v_n = normalize(s * (in_p.x / r.x) + ax * (in_p.y / r.y) + f * (in_p.z / r.z));
    v_pos = w;
    v_col = i_col;
    gl_Position = u_vp * vec4(w, 1.0);
    gl_Position.y *= u_flip;
}
"""

MESH_FS = (
    """
#version 330
in vec3 v_pos;
in vec3 v_n;
in vec3 v_col;
out vec4 f_color;
uniform float u_edge_aa;   // 1: fade the silhouette over ~1.5 px (blended, sorted far to near)
"""
    + _COMMON
    + """
void main() {
    vec3 n = normalize(v_n);
    vec3 v = normalize(u_eye - v_pos);
    float ndv = dot(n, v);
    float cover = mix(1.0, clamp(ndv / max(1.5 * fwidth(ndv), 1e-4), 0.0, 1.0), u_edge_aa);
    if (ndv < 0.0) n = -n;
    vec3 alb = v_col;
    float sh = 1.0;
    float kd = max(dot(n, u_key_dir), 0.0);
    float fd = max(dot(n, u_fill_dir), 0.0);
    vec3 h = normalize(u_key_dir + v);
    float sp = max(dot(n, h), 0.0);
    sp *= sp; sp *= sp; sp *= sp;                 // ^8
    float spec = sp * sp * sp * sp * sp * 0.35 * sh; // ^40 without pow()
    float fr = 1.0 - max(dot(n, v), 0.0);
    float rim = fr * fr * fr * (0.35 + 0.65 * max(dot(n, u_rim_dir), 0.0));
    vec3 amb = mix(u_ground, u_sky, n.y * 0.5 + 0.5);
    vec3 lin = alb * (amb + u_key_col * kd * sh + u_fill_col * fd)
             + u_key_col * spec + u_rim_col * rim;
    // (no fog: the dancer is always near the camera's target)
    f_color = vec4(sqrt(clamp(lin / (1.0 + 0.2 * lin), 0.0, 1.0)), cover);
}
"""
)

DEPTH_FS = """
#version 330
out float f_mask;
void main() { f_mask = 1.0; }
"""

FLOOR_VS = """
#version 330
uniform mat4 u_vp;
uniform float u_flip;
uniform vec3 u_center;   // world point under the camera target (y = floor height)
uniform vec3 u_eye;
uniform float u_half;    // half-size of the floor grid (m)
uniform float u_fog_near;
uniform float u_fog_far;
uniform float u_pix;     // size of a pixel at 1 m from the eye (m)
uniform float u_tile;
in vec2 in_xz;           // grid vertex in [-1, 1]^2
out vec2 v_p;            // position in checker squares
out float v_w;           // pixel footprint in squares (anti-aliasing width)
out float v_fog;
void main() {
    vec3 w = vec3(u_center.x + in_xz.x * u_half, u_center.y, u_center.z + in_xz.y * u_half);
    v_p = w.xz / u_tile;
    float dist = length(w - u_eye);
    float h = max(u_eye.y - w.y, 0.05);
    v_w = u_pix * dist / u_tile * (0.35 + 0.65 * dist / h);
    v_fog = smoothstep(u_fog_near, u_fog_far, length(w.xz - u_center.xz));
    gl_Position = u_vp * vec4(w, 1.0);
    gl_Position.y *= u_flip;
}
"""

FLOOR_FS = """
#version 330
in vec2 v_p;
in float v_w;
in float v_fog;
out vec4 f_color;
uniform vec3 u_lit_a;             // final sRGB colours of the two squares
uniform vec3 u_lit_b;
uniform vec3 u_fog_col;
void main() {
    // box-filtered checker: triangle waves whose sign is the square parity
    vec2 t = abs(fract(v_p * 0.5) * 4.0 - 2.0) - 1.0;        // in [-1, 1]
    vec2 c = clamp(t / (2.0 * v_w), -1.0, 1.0);
    float chk = 0.5 + 0.5 * c.x * c.y;
    f_color = vec4(mix(mix(u_lit_a, u_lit_b, chk), u_fog_col, v_fog), 1.0);
}
"""

# Soft shadow: a floor rectangle under the body darkening by the key light's coverage mask.
SHADOW_VS = """
#version 330
uniform mat4 u_vp;
uniform mat4 u_light_vp;
uniform float u_flip;
uniform vec4 u_rect;      // x0, z0, x1, z1 on the floor (m)
uniform float u_floor_y;
in vec2 in_xz;
out vec2 v_luv;
void main() {
    vec2 xz = mix(u_rect.xy, u_rect.zw, in_xz * 0.5 + 0.5);
    vec3 w = vec3(xz.x, u_floor_y + 0.0005, xz.y);
    vec4 lp = u_light_vp * vec4(w, 1.0);
    v_luv = lp.xy / lp.w * 0.5 + 0.5;
    gl_Position = u_vp * vec4(w, 1.0);
    gl_Position.y *= u_flip;
}
"""

SHADOW_FS = """
#version 330
uniform sampler2D u_shadow_mask;   // 1 where the body blocks the key light
uniform float u_strength;
uniform vec2 u_texel;              // blur offset (mask texels)
in vec2 v_luv;
out vec4 f_color;
void main() {
    // four bilinear taps: a soft (tent-filtered) penumbra from the low-resolution mask
    float m = texture(u_shadow_mask, v_luv + vec2(-u_texel.x, -u_texel.y)).r
            + texture(u_shadow_mask, v_luv + vec2(u_texel.x, -u_texel.y)).r
            + texture(u_shadow_mask, v_luv + vec2(-u_texel.x, u_texel.y)).r
            + texture(u_shadow_mask, v_luv + vec2(u_texel.x, u_texel.y)).r;
    f_color = vec4(0.0, 0.0, 0.0, u_strength * 0.25 * m);
}
"""

# Contact decals: one instanced quad per foot, blended (premultiplied) over the floor.
DECAL_VS = """
#version 330
uniform mat4 u_vp;
uniform float u_flip;
uniform float u_floor_y;
in vec2 in_xz;              // quad corner in [-1, 1]^2
in vec4 i_foot;             // x, z, radius, contact 0..1
out vec2 v_q;
out float v_on;
void main() {
    v_q = in_xz * 1.7;
    v_on = i_foot.w;
    vec3 w = vec3(i_foot.x + v_q.x * i_foot.z, u_floor_y + 0.001, i_foot.y + v_q.y * i_foot.z);
    gl_Position = u_vp * vec4(w, 1.0);
    gl_Position.y *= u_flip;
}
"""

DECAL_FS = """
#version 330
in vec2 v_q;
in float v_on;
out vec4 f_color;
uniform vec3 u_contact_col;   // sRGB glow colour
void main() {
    float d2 = dot(v_q, v_q);
    float a = max(1.0 - d2 * 0.5, 0.0);            // contact darkening under the foot
    float dark = 0.45 * a * a;
    float d = sqrt(d2);
    float rg = max(1.0 - abs(d - 1.25) * 5.0, 0.0); // ring around a planted foot
    float glow = (rg * rg * (3.0 - 2.0 * rg) + 0.25 * a) * v_on;
    f_color = vec4(u_contact_col * glow * 0.8, dark * (1.0 - 0.5 * v_on));
}
"""

BG_VS = """
#version 330
uniform float u_flip;
uniform mat4 u_inv_vp;
uniform vec3 u_eye;
uniform vec3 u_bg_top;     // sRGB, straight up
uniform vec3 u_fog_col;    // sRGB, at the horizon (= the floor's fog)
uniform float u_ylo;       // NDC row of the horizon: the strip covers [u_ylo, 1]
in vec2 in_xy;             // a strip of rows over the screen: colour per vertex
out vec3 v_col;
void main() {
    vec2 xy = vec2(in_xy.x, mix(u_ylo, 1.0, in_xy.y * 0.5 + 0.5));
    vec4 far = u_inv_vp * vec4(xy, 1.0, 1.0);
    vec3 d = normalize(far.xyz / far.w - u_eye);
    v_col = mix(u_fog_col, u_bg_top, smoothstep(-0.02, 0.3, d.y));
    gl_Position = vec4(xy, 1.0, 1.0);
    gl_Position.y *= u_flip;
}
"""

BG_FS = """
#version 330
in vec3 v_col;
out vec4 f_color;
void main() {
    f_color = vec4(v_col, 1.0);
}
"""

OVERLAY_VS = """
#version 330
uniform float u_flip;
uniform vec4 u_rect;       // x0, y0, x1, y1 in NDC (y up)
in vec2 in_uv;
out vec2 v_uv;
void main() {
    v_uv = in_uv;
    vec2 xy = mix(u_rect.xy, u_rect.zw, in_uv);
    gl_Position = vec4(xy, 0.0, 1.0);
    gl_Position.y *= u_flip;
}
"""

OVERLAY_FS = """
#version 330
uniform sampler2D u_tex;
uniform float u_vflip;     // 1: the texture's rows are top-down
uniform vec2 u_uvscale;    // used part of the texture
in vec2 v_uv;
out vec4 f_color;
void main() {
    vec2 uv = vec2(v_uv.x, mix(v_uv.y, 1.0 - v_uv.y, u_vflip)) * u_uvscale;
    f_color = texture(u_tex, uv);
}
"""
