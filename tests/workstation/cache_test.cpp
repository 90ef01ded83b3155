// The image cache: bounded in bytes, least recently used out first, and keyed by everything an
// image depends on (a changed mapping, camera, size, phase or method never serves an old image).
#include <QTest>

#include "app/workstation/core/lru_cache.h"
#include "app/workstation/core/view_render.h"

using echo4d::workstation::LruCache;
using echo4d::workstation::ViewSpec;

class CacheTest : public QObject {
  Q_OBJECT

 private slots:
  void staysWithinItsBytesEvictingTheLeastRecentlyUsed() {
    LruCache<int> cache(100);
    cache.insert("a", std::make_shared<const int>(1), 40);
    cache.insert("b", std::make_shared<const int>(2), 40);
    QCOMPARE(cache.bytes(), std::size_t{80});
    QVERIFY(cache.find("a"));  // a is now more recent than b
    cache.insert("c", std::make_shared<const int>(3), 40);
    QVERIFY(cache.bytes() <= cache.capacity());
    QVERIFY(!cache.contains("b"));
    QVERIFY(cache.contains("a") && cache.contains("c"));
    QCOMPARE(*cache.find("c"), 3);
  }

  void anEntryLargerThanTheCapacityIsNotKept() {
    LruCache<int> cache(10);
    cache.insert("small", std::make_shared<const int>(1), 5);
    cache.insert("big", std::make_shared<const int>(2), 11);
    QVERIFY(!cache.contains("big"));
    QVERIFY(cache.contains("small"));
  }

  void replacingAKeyCountsItsBytesOnce() {
    LruCache<int> cache(100);
    cache.insert("a", std::make_shared<const int>(1), 30);
    cache.insert("a", std::make_shared<const int>(2), 50);
    QCOMPARE(cache.bytes(), std::size_t{50});
    QCOMPARE(cache.size(), std::size_t{1});
    QCOMPARE(*cache.find("a"), 2);
  }

  void shrinkingTheCapacityEvicts() {
    LruCache<int> cache(100);
    for (int i = 0; i < 10; ++i)
      cache.insert(std::to_string(i), std::make_shared<const int>(i), 10);
    cache.set_capacity(35);
    QCOMPARE(cache.size(), std::size_t{3});
    QVERIFY(cache.contains("9") && cache.contains("8") && cache.contains("7"));
  }

  void anEvictedImageStaysAliveWhileShown() {
    LruCache<int> cache(10);
    cache.insert("a", std::make_shared<const int>(7), 10);
    std::shared_ptr<const int> shown = cache.find("a");
    cache.insert("b", std::make_shared<const int>(8), 10);
    QVERIFY(!cache.contains("a"));
    QCOMPARE(*shown, 7);
  }

  void theKeyChangesWithEverythingTheImageDependsOn() {
    const ViewSpec base;
    const std::string key = base.key();
    QCOMPARE(ViewSpec(base).key(), key);
    std::vector<std::pair<const char*, std::function<void(ViewSpec&)>>> changes = {
        {"phase", [](ViewSpec& v) { v.phase = 1; }},
        {"method", [](ViewSpec& v) { v.method = "cylpc"; }},
        {"knob", [](ViewSpec& v) { v.method = "cylcp:rel-tol=0.01"; }},
        {"camera", [](ViewSpec& v) { v.camera = "eye=0,0,100;at=0,0,0;up=0,1,0;fov=30"; }},
        {"width", [](ViewSpec& v) { v.width = 255; }},
        {"height", [](ViewSpec& v) { v.height = 257; }},
        {"mip", [](ViewSpec& v) { v.mip = true; }},
        {"rel_tol", [](ViewSpec& v) { v.rel_tol = 0.001; }},
        {"level", [](ViewSpec& v) { v.mapping.level += 1e-12; }},
        {"shell", [](ViewSpec& v) { v.mapping.shell_width_mm = 3; }},
        {"transparency", [](ViewSpec& v) { v.mapping.transparency = 0.2; }},
        {"thickness", [](ViewSpec& v) { v.mapping.thickness_mm = 2; }},
        {"smoothing", [](ViewSpec& v) { v.mapping.smoothing_passes = 3; }},
        {"ambient", [](ViewSpec& v) { v.mapping.ambient = 0.2; }},
        {"diffuse", [](ViewSpec& v) { v.mapping.diffuse = 0.6; }},
        {"specular", [](ViewSpec& v) { v.mapping.specular = 0.1; }},
        {"shininess", [](ViewSpec& v) { v.mapping.shininess = 8; }},
        {"light", [](ViewSpec& v) { v.mapping.light.x() = 0.5; }},
        {"light frame",
         [](ViewSpec& v) { v.mapping.light_frame = echo4d::recon::LightFrame::viewer; }},
    };
    for (const auto& [what, change] : changes) {
      ViewSpec v = base;
      change(v);
      QVERIFY2(v.key() != key, what);
    }
  }
};

QTEST_GUILESS_MAIN(CacheTest)
#include "cache_test.moc"
