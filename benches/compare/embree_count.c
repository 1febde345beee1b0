/* Traces one dumped ray set through Embree 3 once, one ray at a time, for counting the
 * instructions each query takes under callgrind (benches/compare/instructions.py).
 *
 * usage: embree_count DUMP_DIR tris|spheres SET.rays
 * The scene is rebuilt from the harness's dump (embree_bench.c, EMBREE_BENCH_DUMP) as the
 * harness builds it: all triangles, or all spheres as sphere points, HIGH build quality.
 * A set whose name contains "shadow" is traced with rtcOccluded1, the others with
 * rtcIntersect1; prints the hit count, which must match the harness's and penumbra's.
 * EMBREE_BENCH_ROBUST=1 builds the scene in Embree's robust (watertight) mode, as the
 * harness does with it.
 */
#include <embree3/rtcore.h>
#include <pmmintrin.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <xmmintrin.h>

static void *slurp(const char *dir, const char *name, size_t *bytes) {
  char path[4096];
  snprintf(path, sizeof path, "%s%s%s", dir, dir[0] ? "/" : "", name);
  FILE *f = fopen(path, "rb");
  if (!f) { perror(path); exit(1); }
  fseek(f, 0, SEEK_END); *bytes = (size_t)ftell(f); fseek(f, 0, SEEK_SET);
  void *b = malloc(*bytes ? *bytes : 1);
  if (fread(b, 1, *bytes, f) != *bytes) { fprintf(stderr, "%s: short read\n", path); exit(1); }
  fclose(f);
  return b;
}

static RTCScene scene(RTCDevice d, const char *dump, const char *kind) {
  RTCScene s = rtcNewScene(d);
  rtcSetSceneBuildQuality(s, RTC_BUILD_QUALITY_HIGH);
  const char *robust = getenv("EMBREE_BENCH_ROBUST");
  if (robust && atoi(robust)) rtcSetSceneFlags(s, RTC_SCENE_FLAG_ROBUST);
  size_t nv, ni;
  RTCGeometry g;
  if (!strcmp(kind, "tris")) {
    float *v = slurp(dump, "tris_vertices.f32", &nv);
    unsigned *ix = slurp(dump, "tris_indices.u32", &ni);
    g = rtcNewGeometry(d, RTC_GEOMETRY_TYPE_TRIANGLE);
    memcpy(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, nv / 12), v, nv);
    memcpy(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, ni / 12), ix, ni);
  } else {
    float *v = slurp(dump, "spheres.f32", &nv);
    g = rtcNewGeometry(d, RTC_GEOMETRY_TYPE_SPHERE_POINT);
    memcpy(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, 16, nv / 16), v, nv);
  }
  rtcCommitGeometry(g); rtcAttachGeometry(s, g); rtcReleaseGeometry(g);
  rtcCommitScene(s);
  return s;
}

int main(int argc, char **argv) {
  if (argc != 4) { fprintf(stderr, "usage: embree_count DUMP_DIR tris|spheres SET.rays\n"); return 2; }
  _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON); /* as the harness runs */
  _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
  RTCDevice d = rtcNewDevice("threads=1");
  RTCScene s = scene(d, argv[1], argv[2]);
  size_t bytes;
  float *rays = slurp("", argv[3], &bytes);
  size_t n = bytes / 32, hits = 0;
  int shadow = strstr(argv[3], "shadow") != NULL;
  for (size_t i = 0; i < n; i++) {
    const float *q = rays + 8 * i;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    struct RTCRayHit rh;
    rh.ray.org_x = q[0]; rh.ray.org_y = q[1]; rh.ray.org_z = q[2]; rh.ray.tnear = q[3];
    rh.ray.dir_x = q[4]; rh.ray.dir_y = q[5]; rh.ray.dir_z = q[6]; rh.ray.tfar = q[7];
    rh.ray.time = 0.f; rh.ray.mask = 0xFFFFFFFF; rh.ray.id = 0; rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID; rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    if (shadow) {
      rtcOccluded1(s, &ctx, &rh.ray);
      hits += rh.ray.tfar < 0.f;
    } else {
      rtcIntersect1(s, &ctx, &rh);
      hits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
    }
  }
  printf("%zu rays, %zu hits\n", n, hits);
  rtcReleaseScene(s); rtcReleaseDevice(d);
  return 0;
}
