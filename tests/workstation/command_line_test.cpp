// echo4d-workstation's command line, run as a user runs it: a bad flag, a bad path or a method
// the study does not offer exits 2 with the command line's message before any window opens (no
// display is even needed); --screenshot and --export-layout write their PNG (and nothing else)
// and exit 0.
#include <QImage>
#include <QProcess>
#include <QTemporaryDir>
#include <QTest>

namespace {

struct Run {
  int status = -1;
  QString err, out;
};

Run run(const QStringList& args, bool with_display) {
  QProcess p;
  QProcessEnvironment env = QProcessEnvironment::systemEnvironment();
  if (with_display) {
    env.insert("QT_QPA_PLATFORM", "offscreen");
  } else {
    // No display at all: a refusal must come before Qt would need one.
    env.remove("DISPLAY");
    env.remove("WAYLAND_DISPLAY");
    env.remove("QT_QPA_PLATFORM");
  }
  p.setProcessEnvironment(env);
  p.start(ECHO4D_WORKSTATION_BINARY, args);
  if (!p.waitForFinished(300000)) {
    p.kill();
    return {};
  }
  return {p.exitStatus() == QProcess::NormalExit ? p.exitCode() : -1,
          QString::fromLocal8Bit(p.readAllStandardError()),
          QString::fromLocal8Bit(p.readAllStandardOutput())};
}

}  // namespace

class CommandLineTest : public QObject {
  Q_OBJECT

 private slots:
  void badFlagsAndPathsExitTwoBeforeAnyWindow() {
    const QString sample = QString(ECHO4D_SOURCE_DIR) + "/sample_data/study";
    struct Case {
      QStringList args;
      QString message;
    };
    const std::vector<Case> cases = {
        {{"--no-such-flag"}, "no-such-flag"},
        {{"/no/such/study"}, "/no/such/study: no such file or folder"},
        {{QString(ECHO4D_SOURCE_DIR) + "/README.md"}, "not a study folder"},
        {{QString(ECHO4D_SOURCE_DIR) + "/docs"}, "not a study"},
        {{sample, "--methods", "cp"}, "method 'cp'"},
        {{sample, "--methods", "cylpc:step=-1"}, "step"},
        {{sample, "--layout", "3x3"}, "--layout"},
        {{sample, "--size", "0x10"}, "--size"},
        {{sample, "--phase", "8"}, "the study has 8 phases"},
        {{sample, "--camera", "eye=1,2"}, "--camera"},
        {{sample, "--mapping", "level=2"}, "--preset/--mapping"},
        {{sample, "--crop", "1,2,3"}, "--crop needs six"},
        {{sample, "--crop", "0,1,0,1,2,1"}, "zmin 2 is above zmax 1"},
        {{sample, "--clip", "0,0,0,1"}, "must not be zero"},
        {{sample, "--screenshot", "x.jpg"}, "must end in .png"},
        {{sample, "--screenshot", "a.png", "--export-layout", "b.png"}, "exclude each other"},
        {{sample, "--error-view", "5"}, "--error-view 5: a panel number, 1 to 4"},
        {{sample, "--error-view", "1:colour"}, "the kind is width or difference"},
        {{sample, "--methods", "cylcp", "--error-view", "2"}, "panel 2, but the layout has 1"},
        {{sample, "--methods", "cylcp,splat", "--reference", "3"}, "panel 3, but the layout has 2"},
        {{sample, "--reference", "first"}, "--reference first: a panel number"},
        {{"a", "b"}, "unexpected argument 'b'"},
    };
    for (const Case& c : cases) {
      const Run r = run(c.args, false);
      QVERIFY2(r.status == 2,
               qPrintable(c.args.join(' ') + " -> " + QString::number(r.status) + ": " + r.err));
      QVERIFY2(r.err.contains(c.message), qPrintable(c.args.join(' ') + ": " + r.err));
      QVERIFY2(r.err.startsWith("echo4d-workstation: error: "), qPrintable(r.err));
    }
  }

  void helpPrintsTheFlagsAndExitsZero() {
    const Run r = run({"--help"}, false);
    QCOMPARE(r.status, 0);
    QVERIFY2(r.out.startsWith("Usage: echo4d-workstation [options] [PATH]"), qPrintable(r.out));
    for (const char* flag :
         {"--methods", "--screenshot", "--export-layout", "--benchmark", "--camera", "--layout",
          "--crop", "--clip", "--error-view", "--reference", "PATH"})
      QVERIFY2(r.out.contains(flag), flag);
  }

  void screenshotAndExportLayoutWriteTheirPngAndExitZero() {
    QTemporaryDir dir;
    const QString shot = dir.filePath("window.png"), layout = dir.filePath("layout.png");
    Run r = run({"--methods", "cylpc,splat", "--size", "64x48", "--screenshot", shot}, true);
    QVERIFY2(r.status == 0, qPrintable(r.err));
    const QImage window(shot);
    QVERIFY(!window.isNull());
    QVERIFY(window.width() > 2 * 64 && window.height() > 48);
    r = run({"--methods", "cylpc", "--size", "64x48", "--export-layout", layout}, true);
    QVERIFY2(r.status == 0, qPrintable(r.err));
    const QImage panels(layout);
    QVERIFY(!panels.isNull());
    // A cut-away with a panel whose method has none: that panel says so, the run still ends.
    const QString cut = dir.filePath("cut.png");
    r = run({"--methods", "cylcp,cylpc", "--size", "48x48", "--crop", "-100,0,-100,100,-100,100",
             "--export-layout", cut},
            true);
    QVERIFY2(r.status == 0, qPrintable(r.err));
    QVERIFY(!QImage(cut).isNull());
    // The error view of both panels, measured against the second.
    const QString errors = dir.filePath("errors.png");
    r = run({"--methods", "cylcp,splat", "--size", "48x48", "--error-view", "1,2", "--reference",
             "2", "--screenshot", errors},
            true);
    QVERIFY2(r.status == 0, qPrintable(r.err));
    QVERIFY(!QImage(errors).isNull());
    // Nothing else was left in the folder (no temporary names).
    QCOMPARE(QDir(dir.path()).entryList(QDir::Files | QDir::Hidden).size(), 4);
  }
};

QTEST_GUILESS_MAIN(CommandLineTest)
#include "command_line_test.moc"
