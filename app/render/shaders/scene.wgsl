// Scene shading: Blinn-Phong with a hemispheric ambient term and one directional light whose
// shadow map is sampled with 3x3 PCF. Colours arrive in sRGB and are shaded in linear space.

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // xyz: eye position
    eye: vec4<f32>,
    // xyz: unit direction toward the light
    light_dir: vec4<f32>,
    // rgb: light colour, w: ambient strength
    light_color: vec4<f32>,
    // x: shadow texel size in uv, y: depth bias, z: normal offset (m), w: 1 to encode sRGB here
    shadow: vec4<f32>,
    // rgb: floor colour (linear), w: grid line strength
    floor: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(1) @binding(0) var shadow_map: texture_depth_2d;
@group(1) @binding(1) var shadow_sampler: sampler_comparison;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) color: vec4<f32>,
    // x: 1 for the floor grid
    @location(7) params: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) params: vec4<f32>,
};

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    return select(pow((x + 0.055) / 1.055, vec3<f32>(2.4)), x / 12.92, x <= vec3<f32>(0.04045));
}

fn linear_to_srgb(c: vec3<f32>) -> vec3<f32> {
    let x = clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
    return select(1.055 * pow(x, vec3<f32>(1.0 / 2.4)) - 0.055, x * 12.92, x <= vec3<f32>(0.0031308));
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: VsOut;
    out.clip = g.view_proj * world;
    out.world = world.xyz;
    // Models are rigid or uniformly scaled (particles), so the model matrix turns normals.
    out.normal = (model * vec4<f32>(v.normal, 0.0)).xyz;
    out.color = vec4<f32>(srgb_to_linear(v.color.rgb), v.color.a);
    out.params = v.params;
    return out;
}

@vertex
fn vs_shadow(v: VsIn) -> @builtin(position) vec4<f32> {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    return g.light_view_proj * model * vec4<f32>(v.position, 1.0);
}

fn lit_fraction(world: vec3<f32>, n: vec3<f32>) -> f32 {
    // Offsetting along the normal keeps surfaces from shadowing themselves (acne).
    let p = g.light_view_proj * vec4<f32>(world + n * g.shadow.z, 1.0);
    let ndc = p.xyz / p.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) || ndc.z > 1.0 {
        return 1.0;
    }
    var sum = 0.0;
    for (var y = -1; y <= 1; y++) {
        for (var x = -1; x <= 1; x++) {
            let offset = vec2<f32>(f32(x), f32(y)) * g.shadow.x;
            sum += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + offset, ndc.z - g.shadow.y);
        }
    }
    return sum / 9.0;
}

// Coverage of grid lines `width` (in cells) wide, anti-aliased over one pixel.
fn grid_lines(coord: vec2<f32>, width: f32) -> f32 {
    let d = abs(fract(coord - 0.5) - 0.5);
    let px = max(fwidth(coord), vec2<f32>(1e-6));
    let a = clamp((d - 0.5 * width) / px, vec2<f32>(0.0), vec2<f32>(1.0));
    return 1.0 - min(a.x, a.y);
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    // Derivatives must be taken in uniform control flow: compute the grid for every fragment.
    let fine = grid_lines(in.world.xy / 0.25, 0.02);
    let coarse = grid_lines(in.world.xy, 0.012);
    let dist = length(g.eye.xyz - in.world);
    // Fading lines with distance avoids moire where they get thinner than a pixel.
    let fade = clamp(1.5 - dist / 6.0, 0.0, 1.0);
    let line = max(0.45 * fine, coarse) * fade * g.floor.w;
    let is_floor = in.params.x > 0.5;
    var base = in.color.rgb;
    if is_floor {
        base = mix(g.floor.rgb, g.floor.rgb * 0.35, line);
    }

    var n = normalize(in.normal);
    let v = normalize(g.eye.xyz - in.world);
    // Both faces are drawn (meshes from files have any winding): light the side we see.
    if dot(n, v) < 0.0 {
        n = -n;
    }
    let l = g.light_dir.xyz;
    let ndl = max(dot(n, l), 0.0);
    let h = normalize(l + v);
    let spec = select(0.0, pow(max(dot(n, h), 0.0), 48.0) * 0.25, ndl > 0.0);
    let lit = lit_fraction(in.world, n);
    let ambient = g.light_color.w * mix(0.55, 1.0, 0.5 + 0.5 * n.z);
    var color = base * (ambient + g.light_color.rgb * ndl * lit) + g.light_color.rgb * spec * lit;
    if g.shadow.w > 0.5 {
        color = linear_to_srgb(color);
    }
    return vec4<f32>(color, in.color.a);
}
