// echo4d export: a sorted study as a ParaView time series (.pvd + one .vts per phase).
#include <QStringList>
#include <cstdio>
#include <string>

#include "acquisition/study.h"
#include "acquisition/study_export.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"

namespace echo4d::cli {

int run_export(const QStringList& args) {
  CommandLine cl("export", "write a sorted study as a ParaView time series (.pvd + .vts)");
  cl.option("study", "the study folder written by 'echo4d sort'", "STUDY_DIR");
  cl.option("pvd", "the folder to write study.pvd and phase_NN.vts into", "OUT_DIR");
  if (!cl.parse(args)) return 0;
  const acquisition::Study study = acquisition::read_study(cl.required_text("study"));
  const std::string out = cl.required_text("pvd");
  acquisition::export_pvd(study, out);
  std::printf("echo4d export: %zu phases -> %s/study.pvd (open it in ParaView)\n",
              study.record.phases.size(), out.c_str());
  return 0;
}

}  // namespace echo4d::cli
