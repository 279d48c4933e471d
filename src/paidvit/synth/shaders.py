"""GLSL 3.30 sources of the renderer: shadow pass, Earth background, spacecraft.

Conventions: positions and directions in the camera frame (OpenCV) unless named
``*_obj`` (body frame). The colour target is RGBA8: R = exposed radiance clipped to
[0, 1], G = over-exposure ``(radiance − 1) / BLOOM_RANGE`` (the bloom source), B = 1 on
the spacecraft (the mask), A = 1 where no light reaches the spacecraft directly (the
key light is occluded or behind the surface and so is every fill light: "shadowed").
"""

from __future__ import annotations

from .domains import MAX_ENV_LOBES as N_ENV
from .domains import MAX_FILL_LIGHTS as N_FILL
from .tango import Material

BLOOM_RANGE = 7.0
"""Radiance above full scale that the G channel can carry (1 + 7 = 8× full scale)."""

N_MATERIALS = len(Material)

_ROD_POSITION = """
vec3 rod_position(float min_radius_per_m) {
    // Rods are widened to a minimum apparent radius (a fraction of a pixel per metre
    // of depth), so they stay continuous in the image and the mask at any distance; a
    // rod's apex (radius 0) opens to that radius too, a flat cap centred on the tip.
    if (dot(in_radial, in_radial) == 0.0) return in_axis;
    float r_min = min_radius_per_m * (u_R * in_axis + u_t).z;
    return in_axis + in_radial * max(in_radius, r_min);
}
"""

SHADOW_VERTEX = (
    """
#version 330
uniform mat3 u_R;
uniform vec3 u_t;
uniform mat4 u_light;  // camera frame -> light clip space
in vec3 in_axis;
in vec3 in_radial;
in float in_radius;
"""
    + _ROD_POSITION
    + """
void main() {
    gl_Position = u_light * vec4(u_R * rod_position(0.0) + u_t, 1.0);
}
"""
)

SHADOW_FRAGMENT = """
#version 330
void main() {}
"""

FULLSCREEN_VERTEX = """
#version 330
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 1.0, 1.0);
}
"""

EARTH_FRAGMENT = f"""
#version 330
uniform vec4 u_K;            // fx, fy, cx, cy of the pinhole render camera
uniform float u_downscale;   // this pass runs at 1/u_downscale of the render resolution
uniform vec3 u_centre;       // Earth centre, Earth radii, camera frame
uniform mat3 u_earth_rot;    // camera frame -> Earth texture frame
uniform vec3 u_sun_dir;
uniform float u_sun;
uniform sampler2D u_albedo;  // equirectangular albedo, R8
out vec4 f_color;
void main() {{
    vec2 uv = gl_FragCoord.xy * u_downscale - 0.5;  // pixel centre in render pixels
    vec3 d = normalize(vec3((uv.x - u_K.z) / u_K.x, (uv.y - u_K.w) / u_K.y, 1.0));
    float b = dot(d, u_centre);
    float c = dot(u_centre, u_centre) - 1.0;
    float disc = b * b - c;
    float radiance = 0.0;
    if (disc > 0.0 && b > 0.0) {{
        vec3 n = normalize(d * (b - sqrt(disc)) - u_centre);
        vec3 m = u_earth_rot * n;
        vec2 tex = vec2(atan(m.y, m.x) / 6.2831853 + 0.5, acos(clamp(m.z, -1.0, 1.0)) / 3.1415927);
        float lit = smoothstep(-0.05, 0.2, dot(n, u_sun_dir)) * max(dot(n, u_sun_dir) + 0.05, 0.0);
        float rim = pow(1.0 - max(dot(n, -d), 0.0), 4.0);
        // the texture is coarse at this scale: modulate it with a 16x finer copy of itself
        float albedo = texture(u_albedo, tex).r * (0.55 + 0.9 * texture(u_albedo, tex * 16.0).r);
        radiance = u_sun * (albedo * lit + 0.25 * rim * sqrt(lit));
    }} else if (b > 0.0) {{
        // thin atmospheric glow just outside the limb
        float h = sqrt(max(dot(u_centre, u_centre) - b * b, 0.0)) - 1.0;
        float day = max(dot(normalize(u_centre), u_sun_dir) + 0.3, 0.0);
        radiance = u_sun * 0.3 * exp(-h * 120.0) * day;
    }}
    float e = radiance;
    f_color = vec4(clamp(e, 0.0, 1.0), clamp((e - 1.0) / {BLOOM_RANGE}, 0.0, 1.0), 0.0, 0.0);
}}
"""

UPSAMPLE_FRAGMENT = """
#version 330
uniform sampler2D u_source;  // a low-resolution background (R, G), bilinearly enlarged
uniform vec2 u_size;         // render size, pixels
out vec4 f_color;
void main() {
    f_color = vec4(texture(u_source, gl_FragCoord.xy / u_size).rg, 0.0, 0.0);
}
"""

SPACECRAFT_VERTEX = (
    """
#version 330
uniform mat3 u_R;
uniform vec3 u_t;
uniform mat4 u_proj;             // camera frame -> clip space of the pinhole render
uniform float u_min_radius_per_m;
in vec3 in_axis;
in vec3 in_radial;
in float in_radius;
in vec3 in_normal;
in float in_material;
out vec3 v_pos;                  // camera frame
out vec3 v_pos_obj;
out vec3 v_normal_obj;
flat out int v_material;
"""
    + _ROD_POSITION
    + """
void main() {
    vec3 p_obj = rod_position(u_min_radius_per_m);
    v_pos = u_R * p_obj + u_t;
    v_pos_obj = p_obj;
    v_normal_obj = in_normal;
    v_material = int(in_material + 0.5);
    gl_Position = u_proj * vec4(v_pos, 1.0);
}
"""
)

_SPACECRAFT_FRAGMENT = f"""
#version 330
#define N_FILL {N_FILL}
#define N_ENV {N_ENV}
%(defines)s
uniform mat3 u_R;
uniform mat4 u_light;
uniform bool u_shadows;
uniform vec3 u_key_dir;
uniform float u_key;
uniform vec3 u_fill_dir[N_FILL];
uniform float u_fill[N_FILL];
uniform int u_n_fill;                // fill lights in use (the first u_n_fill)
uniform float u_ambient;
uniform float u_spec_gain;
uniform float u_shininess_scale;
uniform float u_albedo[{N_MATERIALS}];
uniform float u_spec[{N_MATERIALS}];
uniform float u_shininess[{N_MATERIALS}];
uniform float u_wrinkle[{N_MATERIALS}];
uniform sampler2D u_wrinkle_tex;     // RG8: height-field slopes, tileable
uniform sampler2DShadow u_shadow_map;
// the key light's beam (u_beam.x <= 0: unlimited)
uniform vec3 u_beam_centre;          // a point on the beam axis, camera frame
uniform vec3 u_beam;                 // radius, soft-edge width (m), hot-spot fall-off
#ifdef MOCKUP
uniform float u_mirror[{N_MATERIALS}];  // environment reflectance at normal incidence
uniform sampler2D u_crinkle_tex;     // RG8: facet slopes of crinkled foil, tileable
uniform float u_crinkle;             // facet-normal strength
uniform float u_crinkle_period;      // metres per texture tile
uniform float u_anisotropy;          // MLI highlight exponent ratio along / across the folds
uniform vec4 u_cells;                // solar cells: pitch x, y (m), gap fraction x, y
uniform vec3 u_cells_look;           // gap albedo, gap specular, tile shade jitter
uniform vec4 u_rad_box;              // radiator area on the ±x sides: y0, z0, y1, z1 (m)
uniform vec4 u_rad;                  // radiator tiles: albedo, specular, shininess, mirror
uniform vec4 u_rad_cells;            // their pitch x, y (m), gap fraction x, y
uniform vec3 u_rad_look;             // gap albedo, gap specular, tile shade jitter
// what mirror-like surfaces reflect
uniform int u_n_env;
uniform vec3 u_env_dir[N_ENV];
uniform vec2 u_env_cos[N_ENV];       // cos of (radius + edge), cos of (radius - edge)
uniform float u_env_radiance[N_ENV];
uniform bool u_env_key_lobe;         // lobe 0 is the key light (shadowed like it)
uniform vec3 u_room_dir;
uniform vec2 u_room;                 // room radiance on its dark and its bright side
#endif
in vec3 v_pos;
in vec3 v_pos_obj;
in vec3 v_normal_obj;
flat in int v_material;
out vec4 f_color;

vec2 face_uv(vec3 p, vec3 n) {{
    vec3 a = abs(n);
    if (a.x > a.y && a.x > a.z) return p.yz;
    if (a.y > a.z) return p.xz;
    return p.xy;
}}

vec3 any_tangent(vec3 n) {{
    return normalize(cross(n, abs(n.z) < 0.9 ? vec3(0.0, 0.0, 1.0) : vec3(1.0, 0.0, 0.0)));
}}

vec3 slope_normal(vec3 n, vec2 slope, float amount) {{
    vec3 t = any_tangent(n);
    vec3 b = cross(n, t);
    return normalize(n + amount * (slope.x * t + slope.y * b));
}}

vec3 perturbed_normal(vec3 n, float amount) {{
    if (amount <= 0.0) return n;
    vec2 slope = texture(u_wrinkle_tex, face_uv(v_pos_obj, n) * 1.3).rg * 2.0 - 1.0;
    return slope_normal(n, slope, amount);
}}

float key_visibility(vec3 n) {{
    if (!u_shadows) return 1.0;
    vec4 s = u_light * vec4(v_pos + n * 0.004, 1.0);
    vec3 c = s.xyz / s.w * 0.5 + 0.5;
    if (any(lessThan(c, vec3(0.0))) || any(greaterThan(c, vec3(1.0)))) return 1.0;
    return texture(u_shadow_map, c);
}}

float key_beam() {{
    if (u_beam.x <= 0.0) return 1.0;
    vec3 d = v_pos - u_beam_centre;
    float across = length(d - u_key_dir * dot(d, u_key_dir));
    float r = min(across / u_beam.x, 1.0);  // the hot spot keeps the core's mean irradiance
    float profile = (1.0 - u_beam.z * r * r) / (1.0 - 0.5 * u_beam.z);
    return profile * (1.0 - smoothstep(u_beam.x, u_beam.x + u_beam.y, across));
}}

float blinn_phong(vec3 n, vec3 v, vec3 l, float spec, float shin) {{
    float nl = dot(n, l);
    if (nl <= 0.0) return 0.0;
    vec3 h = normalize(l + v);
    return spec * pow(max(dot(n, h), 0.0), shin) * (shin + 8.0) / 25.0;
}}

#ifdef MOCKUP
vec3 crinkled_normal(vec3 n, vec3 n_face, float amount) {{
    vec2 uv = face_uv(v_pos_obj, n_face) / u_crinkle_period;
    vec2 slope = texture(u_crinkle_tex, uv).rg * 2.0 - 1.0;
    return slope_normal(n, slope, amount);
}}

float tile_shade(vec2 tile) {{
    return fract(sin(dot(tile, vec2(12.9898, 78.233))) * 43758.5453) * 2.0 - 1.0;
}}

void tiles(vec2 p, vec4 cells, vec3 look, inout float albedo, inout float spec) {{
    // a grid of tiles of pitch cells.xy with gaps of fraction cells.zw, shades varying
    vec2 q = p / cells.xy;
    vec2 f = fract(q);
    vec2 g = step(f, 0.5 * cells.zw) + step(1.0 - 0.5 * cells.zw, f);
    float gap = clamp(g.x + g.y, 0.0, 1.0);
    albedo = mix(albedo * (1.0 + look.z * tile_shade(floor(q))), look.x, gap);
    spec = mix(spec, look.y, gap);
}}

bool on_radiator(vec3 p, vec3 n) {{
    return abs(n.x) > 0.5 && p.y > u_rad_box.x && p.z > u_rad_box.y
        && p.y < u_rad_box.z && p.z < u_rad_box.w;
}}

float anisotropic_phong(vec3 n, vec3 v, vec3 l, float spec, float shin, float a, vec3 fold) {{
    // Ashikhmin-Shirley lobe: exponent shin * a along the fold direction, shin / a across
    // it; a = 1 is exactly the Blinn-Phong lobe (then any tangent will do)
    float nl = dot(n, l);
    if (nl <= 0.0) return 0.0;
    vec3 h = normalize(l + v);
    vec3 t = fold - n * dot(fold, n);
    t = dot(t, t) > 1e-6 ? normalize(t) : any_tangent(n);
    vec3 b = cross(n, t);
    float nu = shin * a, nv = shin / a;
    float nh = max(dot(n, h), 0.0);
    float ht = dot(h, t), hb = dot(h, b);
    float e = (nu * ht * ht + nv * hb * hb) / max(1.0 - nh * nh, 1e-6);
    return spec * pow(nh, e) * sqrt((nu + 8.0) * (nv + 8.0)) / 25.0;
}}

float environment(vec3 r, float key_vis) {{
    float radiance = mix(u_room.x, u_room.y, 0.5 + 0.5 * dot(r, u_room_dir));
    for (int i = 0; i < u_n_env; ++i) {{
        float w = smoothstep(u_env_cos[i].x, u_env_cos[i].y, dot(r, u_env_dir[i]));
        if (i == 0 && u_env_key_lobe) w *= key_vis;
        radiance += u_env_radiance[i] * w;
    }}
    return radiance;
}}

#define LOBE(l) anisotropic_phong(n, v, l, spec, shin, aniso, fold_cam)
#else
float solar_grid(vec3 p) {{
    // 1 on the bright interconnect lines between 40 mm x 62 mm cells, else 0
    vec2 cell = fract(p.xy / vec2(0.040, 0.062));
    vec2 line = step(cell, vec2(0.06, 0.04)) + step(vec2(0.97, 0.98), cell);
    return clamp(line.x + line.y, 0.0, 1.0);
}}
#define LOBE(l) blinn_phong(n, v, l, spec, shin)
#endif

void main() {{
    int m = v_material;
    float albedo = u_albedo[m];
    float spec = u_spec[m] * u_spec_gain;
    float shin = max(u_shininess[m] * u_shininess_scale, 1.0);
    float wrinkle = u_wrinkle[m];
    vec3 n_obj = normalize(v_normal_obj);
#ifdef MOCKUP
    // one code path for every material (llvmpipe runs both sides of a branch)
    float mirror = u_mirror[m];
    vec3 n_face = n_obj;
    bool cells = m == 1 && n_obj.z > 0.5;
    bool radiator = m == 0 && on_radiator(v_pos_obj, n_obj);
    bool foil = m == 0 && !radiator;
    if (radiator) {{
        albedo = u_rad.x;
        spec = u_rad.y * u_spec_gain;
        shin = u_rad.z;
        mirror = u_rad.w;
        wrinkle = 0.0;
    }}
    if (cells || radiator) {{
        tiles(cells ? v_pos_obj.xy : v_pos_obj.yz, cells ? u_cells : u_rad_cells,
              cells ? u_cells_look : u_rad_look, albedo, spec);
    }}
    float aniso = foil ? u_anisotropy : 1.0;
    // MLI folds run along body y on the ±x sides, along body x elsewhere
    vec3 fold = abs(n_obj.x) > 0.5 ? vec3(0.0, 1.0, 0.0) : vec3(1.0, 0.0, 0.0);
#else
    if (m == 1 && n_obj.z > 0.5) {{
        float grid = solar_grid(v_pos_obj);
        albedo = mix(albedo, 0.55, grid);
        spec = mix(spec, 0.2, grid);
    }}
#endif
    n_obj = perturbed_normal(n_obj, wrinkle);
#ifdef MOCKUP
    n_obj = crinkled_normal(n_obj, n_face, foil ? u_crinkle : 0.0);
    vec3 fold_cam = u_R * fold;
#endif
    vec3 n = normalize(u_R * n_obj);
    vec3 v = normalize(-v_pos);
    if (dot(n, v) < 0.0) n = -n;
    vec3 n_geo = normalize(u_R * normalize(v_normal_obj));
    if (dot(n_geo, v) < 0.0) n_geo = -n_geo;
    float vis = key_visibility(n_geo) * key_beam();
    float direct = u_key * vis * max(dot(n, u_key_dir), 0.0);
    float radiance = u_ambient * albedo + albedo * direct + u_key * vis * LOBE(u_key_dir);
    for (int i = 0; i < u_n_fill; ++i) {{
        float irradiance = u_fill[i] * max(dot(n, u_fill_dir[i]), 0.0);
        direct += irradiance;
        radiance += albedo * irradiance + u_fill[i] * LOBE(u_fill_dir[i]);
    }}
#ifdef MOCKUP
    if (mirror > 0.0) {{
        float fresnel = mirror + (1.0 - mirror) * pow(1.0 - max(dot(n, v), 0.0), 5.0);
        radiance += fresnel * environment(reflect(-v, n), vis);
    }}
#endif
    float unlit = direct < 1e-4 ? 1.0 : 0.0;  // no light reaches this point directly
    float e = radiance;
    f_color = vec4(clamp(e, 0.0, 1.0), clamp((e - 1.0) / {BLOOM_RANGE}, 0.0, 1.0), 1.0, unlit);
}}
"""


def spacecraft_fragment(mockup: bool) -> str:
    """The spacecraft's fragment shader for the CAD (synthetic) or the mock-up material set.

    Two programs rather than one with a switch: llvmpipe runs both sides of a branch, so
    the CAD program carries none of the mock-up's shading (crinkle facets, tile patterns,
    anisotropic highlights, environment reflections) and costs what it always did.
    """
    return _SPACECRAFT_FRAGMENT % {"defines": "#define MOCKUP 1" if mockup else ""}
