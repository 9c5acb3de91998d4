"""GLSL 3.30 sources of the avatar renderer (see :mod:`livedance.sinks.avatar`).

Every vertex shader multiplies ``gl_Position.y`` by ``u_flip`` (−1 off-screen, so that
``glReadPixels`` returns rows top-down and no CPU flip is needed; +1 on a window).
Lighting is done in linear RGB and tone-mapped + gamma-encoded at the end of each fragment
shader.
"""

# Shared lighting / shadow code, pasted into the fragment shaders.
_COMMON = """
uniform sampler2DShadow u_shadow;
uniform mat4 u_light_vp;
uniform vec2 u_shadow_texel;
uniform vec3 u_eye;
uniform vec3 u_key_dir;     // towards the key light (unit)
uniform vec3 u_fill_dir;
uniform vec3 u_rim_dir;
uniform vec3 u_key_col;
uniform vec3 u_fill_col;
uniform vec3 u_rim_col;
uniform vec3 u_sky;
uniform vec3 u_ground;
uniform vec3 u_fog_col;     // linear
uniform vec3 u_target;      // what the camera looks at (world)
uniform float u_fog_near;
uniform float u_fog_far;

const vec2 TAPS[8] = vec2[](
    vec2(-0.613, 0.617), vec2(0.170, -0.040), vec2(-0.299, -0.792), vec2(0.646, 0.400),
    vec2(0.778, -0.568), vec2(-0.889, -0.157), vec2(0.132, 0.876), vec2(-0.063, -0.290));

float shadow_at(vec3 wpos, float bias, float radius, int taps) {
    vec4 lp = u_light_vp * vec4(wpos, 1.0);
    vec3 c = lp.xyz / lp.w * 0.5 + 0.5;
    if (c.x <= 0.0 || c.x >= 1.0 || c.y <= 0.0 || c.y >= 1.0 || c.z >= 1.0) return 1.0;
    float s = 0.0;
    for (int i = 0; i < taps; ++i)
        s += texture(u_shadow, vec3(c.xy + TAPS[i] * u_shadow_texel * radius, c.z - bias));
    return s / float(taps);
}

vec3 finish(vec3 lin, vec3 wpos) {
    float d = length(wpos.xz - u_target.xz);
    float fog = smoothstep(u_fog_near, u_fog_far, d);
    lin = mix(lin, u_fog_col, fog);
    lin = lin / (1.0 + 0.22 * lin);               // gentle highlight roll-off
    return pow(clamp(lin, 0.0, 1.0), vec3(1.0 / 2.2));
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
"""
    + _COMMON
    + """
void main() {
    vec3 n = normalize(v_n);
    vec3 v = normalize(u_eye - v_pos);
    if (dot(n, v) < 0.0) n = -n;
    vec3 alb = v_col;
    float sh = shadow_at(v_pos + n * 0.01, 0.0015, 1.2, 4);
    float kd = max(dot(n, u_key_dir), 0.0);
    float fd = max(dot(n, u_fill_dir), 0.0);
    vec3 h = normalize(u_key_dir + v);
    float spec = pow(max(dot(n, h), 0.0), 40.0) * 0.35 * sh;
    float rim = pow(1.0 - max(dot(n, v), 0.0), 2.5) * (0.35 + 0.65 * max(dot(n, u_rim_dir), 0.0));
    vec3 amb = mix(u_ground, u_sky, n.y * 0.5 + 0.5);
    vec3 lin = alb * (amb + u_key_col * kd * sh + u_fill_col * fd)
             + u_key_col * spec + u_rim_col * rim;
    f_color = vec4(finish(lin, v_pos), 1.0);
}
"""
)

DEPTH_FS = """
#version 330
void main() {}
"""

FLOOR_VS = """
#version 330
uniform mat4 u_vp;
uniform float u_flip;
uniform vec3 u_center;   // world point under the camera target (y = floor height)
uniform float u_half;    // half-size of the floor quad (m)
in vec2 in_xz;
out vec3 v_pos;
void main() {
    vec3 w = vec3(u_center.x + in_xz.x * u_half, u_center.y, u_center.z + in_xz.y * u_half);
    v_pos = w;
    gl_Position = u_vp * vec4(w, 1.0);
    gl_Position.y *= u_flip;
}
"""

FLOOR_FS = (
    """
#version 330
in vec3 v_pos;
out vec4 f_color;
uniform float u_tile;       // checker square size (m)
uniform vec3 u_floor_a;     // linear colours of the two squares
uniform vec3 u_floor_b;
uniform vec4 u_feet[4];     // (x, z, radius, contact 0..1) of the feet
uniform vec3 u_contact_col;
"""
    + _COMMON
    + """
void main() {
    vec2 p = v_pos.xz / u_tile;
    vec2 w = max(fwidth(p), vec2(1e-4));
    vec2 i = 2.0 * (abs(fract((p - 0.5 * w) * 0.5) - 0.5) - abs(fract((p + 0.5 * w) * 0.5) - 0.5)) / w;
    float chk = 0.5 - 0.5 * i.x * i.y;
    vec3 alb = mix(u_floor_a, u_floor_b, chk);
    float sh = shadow_at(v_pos, 0.002, 2.2, 8);
    float ao = 1.0;
    vec3 glow = vec3(0.0);
    for (int k = 0; k < 4; ++k) {
        vec4 ft = u_feet[k];
        if (ft.z <= 0.0) continue;
        float d = length(v_pos.xz - ft.xy) / ft.z;
        ao *= 1.0 - 0.45 * exp(-d * d * 1.5);
        float ring = exp(-pow((d - 1.25) * 5.0, 2.0)) + 0.35 * exp(-d * d * 0.8);
        glow += u_contact_col * ring * ft.w;
    }
    vec3 lin = alb * (u_sky * 0.9 + u_key_col * max(u_key_dir.y, 0.0) * sh) * ao + glow;
    f_color = vec4(finish(lin, v_pos), 1.0);
}
"""
)

BG_VS = """
#version 330
uniform float u_flip;
in vec2 in_xy;
out float v_y;
void main() {
    v_y = in_xy.y * 0.5 + 0.5;
    gl_Position = vec4(in_xy, 0.9999, 1.0);
    gl_Position.y *= u_flip;
}
"""

BG_FS = """
#version 330
in float v_y;
out vec4 f_color;
uniform vec3 u_bg_top;     // sRGB
uniform vec3 u_bg_bottom;
void main() {
    f_color = vec4(mix(u_bg_bottom, u_bg_top, smoothstep(0.0, 1.0, v_y)), 1.0);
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
in vec2 v_uv;
out vec4 f_color;
void main() {
    f_color = texture(u_tex, vec2(v_uv.x, 1.0 - v_uv.y));
}
"""
