// The "water" look: particles are drawn as soft blobs into an offscreen
// texture; this full-view quad thresholds their accumulated coverage (a
// metaball surface), fills the inside with the water colour and paints a
// lighter foam band just inside the surface.
#import bevy_sprite::mesh2d_vertex_output::VertexOutput

struct Water {
    body: vec4<f32>,
    foam: vec4<f32>,
    // x: threshold, y: foam band width, z: edge softness.
    params: vec4<f32>,
}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> water: Water;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var coverage: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var coverage_sampler: sampler;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let a = textureSample(coverage, coverage_sampler, in.uv).a;
    let t = water.params.x;
    let inside = smoothstep(t - water.params.z, t + water.params.z, a);
    let depth = smoothstep(t, t + water.params.y, a);
    let c = mix(water.foam, water.body, depth);
    return vec4<f32>(c.rgb, c.a * inside);
}
