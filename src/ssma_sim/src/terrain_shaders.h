// GLSL sources of the TerrainRenderer (GLSL 3.30 core), as raw string literals.
// Internal header of terrain_renderer.cpp.
#pragma once

namespace ssma_sim {
namespace shaders {

// Shared by every fragment shader: integer hash noise (exact and identical on every
// driver, unlike sin()-based hashes), value noise, sky colour, fog and a filter that
// fades a noise layer out once a pixel covers more than about one feature of it, so
// that distant ground does not shimmer.
constexpr const char* kCommon = R"GLSL(
uniform vec3 uSunDir;
uniform vec3 uSunColor;
uniform vec3 uAmbient;
uniform vec3 uSkyZenith;
uniform vec3 uSkyHorizon;
uniform float uFogDist;
uniform vec3 uCamPos;

uint hashU(ivec2 c, uint seed) {
  uint h = uint(c.x) * 0x8da6b343u + uint(c.y) * 0xd8163841u + seed * 0xcb1ab31fu;
  h ^= h >> 13; h *= 0x5bd1e995u; h ^= h >> 15; h *= 0x27d4eb2du; h ^= h >> 16;
  return h;
}
float rnd(ivec2 c, uint seed) { return float(hashU(c, seed) >> 8) * (1.0 / 16777216.0); }

// Value noise in [0, 1] with one lattice cell per unit of p.
float vnoise(vec2 p, uint seed) {
  vec2 i = floor(p);
  vec2 f = p - i;
  ivec2 c = ivec2(i);
  float a = rnd(c, seed), b = rnd(c + ivec2(1, 0), seed);
  float d = rnd(c + ivec2(0, 1), seed), e = rnd(c + ivec2(1, 1), seed);
  vec2 u = f * f * (3.0 - 2.0 * f);
  return mix(mix(a, b, u.x), mix(d, e, u.x), u.y);
}

// 1 while a pixel (footprint fw metres) resolves features of `size` metres, 0 once it
// covers about 1.5 of them: the layer is then replaced by its mean.
float aa(float fw, float size) { return 1.0 - smoothstep(0.4, 1.5, fw / size); }

vec3 skyColor(vec3 dir) {
  float e = clamp(dir.z, 0.0, 1.0);
  float t = 1.0 - (1.0 - e) * (1.0 - e) * (1.0 - e);
  return mix(uSkyHorizon, uSkyZenith, t);
}

// Soft shoulder above 0.8 instead of hard clipping, so snow keeps its shading.
vec3 finish(vec3 c) {
  vec3 over = max(c - 0.8, 0.0);
  return min(c, 0.8) + 0.2 * (1.0 - exp(-over * 5.0));
}

// Fog that reaches the horizon colour exactly at uFogDist.
vec3 applyFog(vec3 col, float dist) {
  float x = dist / uFogDist;
  float f = clamp((1.0 - exp(-2.5 * x * x)) / (1.0 - exp(-2.5)), 0.0, 1.0);
  return finish(mix(col, uSkyHorizon, f));
}

// Exposure 0.9: with the default sun, flat ground shows its albedo about 15% brighter.
vec3 lit(vec3 albedo, vec3 n, float wrap) {
  float ndl = max((dot(n, uSunDir) + wrap) / (1.0 + wrap), 0.0);
  return 0.9 * albedo * (uAmbient + uSunColor * ndl);
}

// One round grain per lattice cell of size g, at a random spot inside the cell;
// signed in [-1, 1] (light or dark grains), 0 between grains.
float grains(vec2 p, float g, uint seed) {
  vec2 c = floor(p / g);
  uint h = hashU(ivec2(c), seed);
  float r = g * (0.15 + 0.2 * float((h >> 16) & 0xffu) / 255.0);
  vec2 o = c * g + r + (g - 2.0 * r) * vec2(float(h & 0xffu), float((h >> 8) & 0xffu)) / 255.0;
  return (1.0 - smoothstep(0.6 * r, r, length(p - o))) * (float(h >> 24) / 127.5 - 1.0);
}
)GLSL";

// Terrain colour of one fragment: one of six procedural patterns in world space, lit,
// wet where the pattern says so, fogged. With PATTERN defined (the per-type resolve
// programs) the pattern branch folds away at compile time; without it (the forward
// fallback) `pat` selects at run time. llvmpipe executes every side of a non-uniform
// branch, which is why the default path resolves each type in its own pass.
constexpr const char* kTerrainPatterns = R"GLSL(
#ifdef PATTERN
#define PAT PATTERN
#else
#define PAT pat
#endif
uniform sampler2D uTireTex;
uniform vec2 uTireOrigin;
uniform float uTireRes;
uniform vec2 uTireSize;

// fw: pixel footprint on the ground (m, geometric mean of both axes); fw_max: its
// longer axis, for patterns with a direction (ripples) that alias along it first.
vec3 terrainColor(int pat, vec3 pos, vec3 n, float fw, float fw_max, vec3 base, vec3 sec,
                  float s, float deform) {
  vec2 p = pos.xy;
  vec2 tuv = ((p - uTireOrigin) / uTireRes + 0.5) / uTireSize;
  float mark = textureLod(uTireTex, tuv, 0.0).r * deform;
  vec3 albedo;
  float wet = 0.0;
  if (PAT == 1) {
    // Grass: blades combed along a slowly turning direction, tufts, hue patches. The
    // elongated blade noise is filtered by the longer footprint axis (no moire).
    float ang = 6.2832 * vnoise(p / 12.0, 11u);
    vec2 dir = vec2(cos(ang), sin(ang));
    vec2 q = vec2(dot(p, dir), dot(p, vec2(-dir.y, dir.x)));
    float b1 = mix(0.5, smoothstep(0.25, 0.75, vnoise(vec2(q.x / (0.8 * s), q.y / (0.08 * s)), 12u)),
                   aa(fw_max, 0.08 * s));
    float b2 = mix(0.5, vnoise(vec2(q.x / (2.0 * s), q.y / (0.3 * s)), 13u), aa(fw_max, 0.3 * s));
    float tuft = mix(0.5, vnoise(p / (1.5 * s), 16u), aa(fw, 1.5 * s));
    float hue = 0.6 * vnoise(p / (4.0 * s), 14u) + 0.4 * vnoise(p / (16.0 * s), 15u);
    albedo = mix(base, sec, smoothstep(0.3, 0.8, hue + 0.3 * (tuft - 0.5)));
    albedo *= 0.55 + 0.5 * b1 + 0.4 * (b2 - 0.5) + 0.4 * (tuft - 0.5);
  } else if (PAT == 2) {
    // Gravel: Worley cells as rounded stones of assorted shades, dark grit between.
    vec2 c = p / s;
    vec2 ci = floor(c), cf = c - ci;
    float f1 = 9.0, f2 = 9.0, id = 0.0;
    vec2 dn = vec2(0.0);
    for (int y = -1; y <= 1; ++y) {
      for (int x = -1; x <= 1; ++x) {
        ivec2 cc = ivec2(ci) + ivec2(x, y);
        uint h = hashU(cc, 21u);
        vec2 d = vec2(x, y) + vec2(float(h & 0xffffu), float(h >> 16)) * (1.0 / 65536.0) - cf;
        float dd = dot(d, d);
        if (dd < f1) { f2 = f1; f1 = dd; id = rnd(cc, 22u); dn = d; } else if (dd < f2) { f2 = dd; }
      }
    }
    float a = aa(fw, s);
    float gap = smoothstep(0.0, 0.25, sqrt(f2) - sqrt(f1));
    // Each stone is a dome: its normal tilts away from the stone's centre, so the sun
    // lights one flank and shades the other.
    vec3 dome = normalize(vec3(-1.4 * dn, 1.0));
    float relief = clamp(dot(dome, uSunDir) / max(uSunDir.z, 0.3), 0.3, 1.4);
    float stone = mix(0.5, id, a);
    float clump = vnoise(p / (5.0 * s), 23u) - 0.5;
    float field = vnoise(p / 1.5, 24u) - 0.5;
    vec3 stone_col = mix(sec, base, stone) * (stone > 0.9 ? 1.25 : 1.0);
    albedo = mix(sec * 0.6, stone_col * mix(1.0, relief, a), mix(0.85, gap, a));
    albedo *= 1.0 + 0.35 * clump * aa(fw, 5.0 * s) + 0.25 * field;
  } else if (PAT == 3) {
    // Sand / packed dirt: smooth low-frequency variation with faint wind ripples.
    float low = 0.65 * vnoise(p / (8.0 * s), 31u) + 0.35 * vnoise(p / (2.0 * s), 32u);
    float ang = 0.6 + 1.2 * vnoise(p / (10.0 * s), 33u);
    float phase = dot(p, vec2(cos(ang), sin(ang))) / (0.6 * s) + 3.0 * vnoise(p / (2.0 * s), 34u);
    float ripple = sin(6.2832 * phase) * aa(fw_max, 0.6 * s) * smoothstep(0.3, 0.8, vnoise(p / (3.0 * s), 36u));
    float grain = (vnoise(p / 0.01, 35u) - 0.5) * aa(fw, 0.01);
    albedo = mix(base, sec, smoothstep(0.25, 0.75, low));
    albedo *= 1.0 + 0.06 * ripple + 0.25 * grain;
  } else if (PAT == 4) {
    // Mud: dark and wet, lighter clods, puddles that mirror the sky.
    float m1 = vnoise(p / s, 41u);
    float clod = (vnoise(p / (0.2 * s), 42u) - 0.5) * aa(fw, 0.2 * s);
    float m3 = vnoise(p / (3.0 * s), 43u);
    float puddle = smoothstep(0.56, 0.64, 0.75 * m3 + 0.25 * m1);
    albedo = mix(base, sec, m1) * (1.0 + 0.6 * clod * (1.0 - mark));  // tyres smear clods flat
    albedo *= mix(1.0, 0.55, puddle) * (1.0 - 0.5 * mark);
    wet = max(mix(0.2, 1.0, puddle), 0.3 * mark);
  } else if (PAT == 5) {
    // Snow: bright, soft blue drifts whose undulations shade the surface (a bump from
    // the drift noise's gradient), sparkling crystals near the camera.
    float drift = 0.6 * vnoise(p / (4.0 * s), 52u) + 0.4 * vnoise(p / s, 51u);
    float e = 0.15 * s;
    vec2 grad = vec2(vnoise((p + vec2(e, 0.0)) / s, 51u), vnoise((p + vec2(0.0, e)) / s, 51u)) - vnoise(p / s, 51u);
    n = normalize(n - 0.25 * s / e * vec3(grad, 0.0) * aa(fw, s));
    albedo = mix(base, sec, smoothstep(0.3, 0.75, drift));
    float sparkle = smoothstep(0.8, 0.9, grains(p, 0.025, 53u)) * aa(fw, 0.01);
    albedo += 0.5 * sparkle * (1.0 - mark);
    albedo = mix(albedo, sec * 0.8, 0.65 * mark);  // packed, grey-blue ruts
  } else {
    // Asphalt / concrete: light aggregate speckle on a dark mottled binder.
    vec2 r = vec2(0.866 * p.x - 0.5 * p.y, 0.5 * p.x + 0.866 * p.y) + 17.3;
    float speck = (grains(p, s, 1u) + grains(r, 0.7 * s, 2u)) * aa(fw, 0.4 * s);
    float mott = (vnoise(p / 0.5, 3u) - 0.5) * aa(fw, 0.5);
    float stain = vnoise(p / 4.0, 4u) - 0.5;
    albedo = base * (1.0 + 0.35 * mott + 0.35 * stain);
    albedo = speck > 0.0 ? mix(albedo, sec * 1.2, 0.8 * speck) : albedo * (1.0 + 0.5 * speck);
  }
  vec3 v = normalize(uCamPos - pos);
  vec3 col = lit(albedo, n, 0.0);
  if (PAT == 4) {
    // Water: Schlick Fresnel mirror of the sky plus a sun highlight.
    float fres = 0.02 + 0.98 * pow(1.0 - max(dot(n, v), 0.0), 5.0);
    col = mix(col, skyColor(reflect(-v, n)), wet * fres);
    col += wet * pow(max(dot(n, normalize(uSunDir + v)), 0.0), 80.0) * uSunColor;
  }
  return applyFog(col, length(uCamPos - pos));
}
)GLSL";

// Terrain type of the nearest grid sample: the same rule as World::patchAt.
constexpr const char* kTerrainType = R"GLSL(
uniform usampler2D uTypeTex;
uniform vec2 uGridOrigin;
uniform float uGridRes;
uniform ivec2 uGridSize;
in vec3 vPos;
in vec3 vNormal;
int terrainType(vec2 p) {
  ivec2 g = clamp(ivec2(floor((p - uGridOrigin) / uGridRes + 0.5)), ivec2(0), uGridSize - 1);
  return int(texelFetch(uTypeTex, g, 0).r);
}
// Ground footprint of this pixel, from the screen derivatives of the world position.
vec2 footprint() {
  float lx = length(dFdx(vPos)), ly = length(dFdy(vPos));
  return vec2(1.2 * sqrt(lx * ly), max(lx, ly));
}
)GLSL";

constexpr const char* kTerrainVert = R"GLSL(
#version 330 core
layout(location = 0) in vec3 aPos;
layout(location = 1) in vec3 aNormal;
uniform mat4 uViewProj;
out vec3 vPos;
out vec3 vNormal;
void main() {
  vPos = aPos;
  vNormal = aNormal;
  gl_Position = uViewProj * vec4(aPos, 1.0);
}
)GLSL";

// Forward fallback (no ARB_shader_stencil_export): all types in one program.
constexpr const char* kTerrainForwardFrag = R"GLSL(
out vec4 fragColor;
uniform vec3 uBase[16];
uniform vec3 uSecond[16];
uniform int uPattern[16];
uniform float uScale[16];
uniform float uDeform[16];
void main() {
  vec2 fw = footprint();
  int t = terrainType(vPos.xy);
  fragColor = vec4(terrainColor(uPattern[t], vPos, normalize(vNormal), fw.x, fw.y, uBase[t],
                                uSecond[t], uScale[t], uDeform[t]), 1.0);
}
)GLSL";

// Deferred path, pass 1: position, normal and footprint into a G-buffer; the type (+1)
// into the stencil buffer, which then lets each per-type pass skip all other pixels.
constexpr const char* kTerrainGbufferFrag = R"GLSL(
layout(location = 1) out vec4 gPos;
layout(location = 2) out vec4 gNormal;
void main() {
  vec2 fw = footprint();
  gPos = vec4(vPos, fw.x);
  gNormal = vec4(normalize(vNormal), fw.y);
  gl_FragStencilRefARB = terrainType(vPos.xy) + 1;
}
)GLSL";

// Deferred path, pass 2 (one full-screen pass per terrain type, stencil-selected).
constexpr const char* kTerrainResolveFrag = R"GLSL(
out vec4 fragColor;
uniform sampler2D uGPos;
uniform sampler2D uGNormal;
uniform vec3 uTypeBase;
uniform vec3 uTypeSecond;
uniform float uTypeScale;
uniform float uTypeDeform;
void main() {
  ivec2 q = ivec2(gl_FragCoord.xy);
  vec4 a = texelFetch(uGPos, q, 0);
  vec4 b = texelFetch(uGNormal, q, 0);
  fragColor = vec4(terrainColor(PATTERN, a.xyz, normalize(b.xyz), a.w, b.w, uTypeBase,
                                uTypeSecond, uTypeScale, uTypeDeform), 1.0);
}
)GLSL";

// Trees and rocks, instanced. A unit mesh is scaled per instance: tree parts by
// (radius, radius, height) for the trunk and (crown_radius, crown_radius, height) for
// the crown; rocks are a unit icosphere made lumpy by a seeded displacement.
constexpr const char* kObjectVert = R"GLSL(
#version 330 core
layout(location = 0) in vec3 aPos;
layout(location = 1) in vec3 aNormal;
layout(location = 2) in float aPart;    // 0 trunk, 1 crown, 2 rock
layout(location = 3) in vec4 iPosYaw;   // base position, yaw
layout(location = 4) in vec4 iSize;     // radius, height, crown radius, seed in [0, 1)
uniform mat4 uViewProj;
out vec3 vPos;
out vec3 vNormal;
flat out int vPart;
flat out float vSeed;
void main() {
  vec3 scale;
  vec3 local = aPos;
  vec3 offset = vec3(0.0);
  int part = int(aPart + 0.5);
  if (part == 2) {
    float s = iSize.w * 6.2832;
    float f = 1.0 + 0.16 * sin(2.0 * dot(aPos, vec3(2.1, 1.3, -1.7)) + s)
                  + 0.10 * sin(3.0 * dot(aPos, vec3(-1.1, 2.5, 0.7)) + 3.0 * s)
                  + 0.06 * sin(5.0 * dot(aPos, vec3(0.3, -1.9, 2.8)) + 7.0 * s);
    local = aPos * f;
    // Flattened: half the height above the centre, sunk a little into the ground.
    scale = vec3(iSize.x, iSize.x, 0.6 * iSize.y);
    offset = vec3(0.0, 0.0, 0.4 * iSize.y);
  } else {
    float r = part == 0 ? iSize.x : iSize.z;
    scale = vec3(r, r, iSize.y);
  }
  float c = cos(iPosYaw.w), s = sin(iPosYaw.w);
  mat3 yaw = mat3(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
  vPos = iPosYaw.xyz + offset + yaw * (local * scale);
  vNormal = yaw * (aNormal / scale);
  vPart = part;
  vSeed = iSize.w;
  gl_Position = uViewProj * vec4(vPos, 1.0);
}
)GLSL";

constexpr const char* kObjectFrag = R"GLSL(
in vec3 vPos;
in vec3 vNormal;
flat in int vPart;
flat in float vSeed;
out vec4 fragColor;
void main() {
  vec3 facet = normalize(cross(dFdx(vPos), dFdy(vPos)));
  vec3 v = normalize(uCamPos - vPos);
  vec3 col;
  if (vPart == 2) {
    // Rocks are faceted: the face normal from screen derivatives.
    vec3 n = dot(facet, v) < 0.0 ? -facet : facet;
    float grain = vnoise(vPos.xy * 14.0 + vPos.z * 9.0, 61u);
    float lichen = smoothstep(0.6, 0.8, vnoise(vPos.xy * 3.0 + vPos.z * 2.0, 62u));
    vec3 albedo = vec3(0.42, 0.41, 0.39) * (0.75 + 0.5 * vSeed) * (0.85 + 0.3 * grain);
    albedo = mix(albedo, vec3(0.35, 0.38, 0.22), 0.4 * lichen);
    col = lit(albedo, n, 0.0);
  } else if (vPart == 1) {
    vec3 n = normalize(vNormal);
    float needles = vnoise(vPos.xy * 6.0 + vPos.z * 7.0, 71u);
    vec3 albedo = mix(vec3(0.05, 0.13, 0.05), vec3(0.13, 0.25, 0.08), 0.5 * needles + 0.5 * vSeed);
    col = lit(albedo, n, 0.5);  // foliage scatters light: wrapped diffuse
  } else {
    vec3 n = normalize(vNormal);
    float bark = vnoise(vec2((vPos.x + vPos.y) * 25.0, vPos.z * 2.5), 81u);
    col = lit(vec3(0.26, 0.18, 0.11) * (0.7 + 0.5 * bark), n, 0.2);
  }
  fragColor = vec4(applyFog(col, length(uCamPos - vPos)), 1.0);
}
)GLSL";

// Sky: a full-screen triangle at the far plane, drawn last so only pixels that no
// geometry covered are shaded. The view ray comes from the pinhole intrinsics.
constexpr const char* kSkyVert = R"GLSL(
#version 330 core
void main() {
  vec2 p = vec2(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID >> 1) * 4 - 1));
  gl_Position = vec4(p, 1.0, 1.0);
}
)GLSL";

constexpr const char* kSkyFrag = R"GLSL(
out vec4 fragColor;
uniform mat3 uMapFromOptical;
uniform vec4 uIntrinsics;  // fx, fy, cx, cy
uniform float uImageHeight;
void main() {
  // Pixel centres lie at integer (u, v), row 0 at the top of the output image.
  float u = gl_FragCoord.x - 0.5;
  float v = uImageHeight - gl_FragCoord.y - 0.5;
  vec3 ray = vec3((u - uIntrinsics.z) / uIntrinsics.x, (v - uIntrinsics.w) / uIntrinsics.y, 1.0);
  vec3 dir = normalize(uMapFromOptical * ray);
  vec3 col = skyColor(dir);
  if (uSunDir.z > 0.0) {
    // Sun disc (about 0.8 deg) and a glow of cos^128, by squaring: pow() is slow on CPUs.
    float c = max(dot(dir, uSunDir), 0.0);
    float g = c * c;
    g *= g; g *= g; g *= g; g *= g; g *= g; g *= g;
    col += uSunColor * (smoothstep(0.9999, 0.99992, c) * 1.5 + 0.3 * g);
  }
  fragColor = vec4(finish(col), 1.0);
}
)GLSL";

}  // namespace shaders
}  // namespace ssma_sim
