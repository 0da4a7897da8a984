// The scene: one lit, fogged pipeline for every mesh (static town geometry
// drawn as one instance at the origin, cars as instances of a unit car), and a
// sky gradient drawn first behind everything.

struct Globals {
    clip_from_world: mat4x4<f32>,
    world_from_clip: mat4x4<f32>,
    // xyz: eye position (m); w: fog density (1/m), 0 for the bird's-eye view.
    eye: vec4<f32>,
    // xyz: unit direction toward the sun; w: ambient share.
    sun: vec4<f32>,
    sky_horizon: vec4<f32>,
    sky_zenith: vec4<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // rgb: linear colour; a: how much the instance's paint replaces it.
    @location(2) color: vec4<f32>,
};

struct InstanceIn {
    // xyz: position (m); w: yaw about z (rad).
    @location(3) pose: vec4<f32>,
    // xyz: scale per axis.
    @location(4) scale: vec4<f32>,
    @location(5) paint: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // From the eye to the point, metres (for the fog).
    @location(0) from_eye: vec3<f32>,
    // Lit colour: every face is flat and the light directional, so lighting
    // per vertex is exact and leaves the (software-rasterised) fragments
    // only the fog.
    @location(1) lit: vec3<f32>,
};

fn rotate_z(v: vec3<f32>, yaw: f32) -> vec3<f32> {
    let c = cos(yaw);
    let s = sin(yaw);
    return vec3<f32>(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
}

@vertex
fn vs_main(v: VertexIn, inst: InstanceIn) -> VertexOut {
    var out: VertexOut;
    let world = rotate_z(v.position * inst.scale.xyz, inst.pose.w) + inst.pose.xyz;
    out.clip = globals.clip_from_world * vec4<f32>(world, 1.0);
    out.from_eye = world - globals.eye.xyz;
    // Inverse-transpose of rotation * scale: rotate the normal divided by the scale.
    let n = normalize(rotate_z(v.normal / inst.scale.xyz, inst.pose.w));
    let albedo = mix(v.color.rgb, inst.paint.rgb, v.color.a);
    let ambient = globals.sun.w;
    let diffuse = max(dot(n, globals.sun.xyz), 0.0);
    // Sky light from above, a little bounce from the ground.
    let hemi = 0.5 + 0.5 * n.z;
    out.lit = albedo * (ambient * (0.6 + 0.4 * hemi) + (1.0 - ambient) * diffuse);
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let fog = 1.0 - exp(-length(in.from_eye) * globals.eye.w);
    return vec4<f32>(mix(in.lit, globals.sky_horizon.rgb, fog), 1.0);
}

struct SkyOut {
    @builtin(position) clip: vec4<f32>,
    // The (unnormalised) view ray: affine in screen space on the near plane,
    // so it is interpolated instead of unprojected per pixel.
    @location(0) ray: vec3<f32>,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyOut {
    // One triangle that covers the screen.
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    var out: SkyOut;
    out.clip = vec4<f32>(x, y, 0.0, 1.0);
    // With reversed Z, depth 1 is the near plane.
    let p = globals.world_from_clip * vec4<f32>(x, y, 1.0, 1.0);
    out.ray = p.xyz / p.w - globals.eye.xyz;
    return out;
}

@fragment
fn fs_sky(in: SkyOut) -> @location(0) vec4<f32> {
    let up = clamp(in.ray.z * inverseSqrt(dot(in.ray, in.ray)), 0.0, 1.0);
    return vec4<f32>(mix(globals.sky_horizon.rgb, globals.sky_zenith.rgb, sqrt(up)), 1.0);
}
