// Every echo4d subcommand: a name, a one-line summary and an entry point taking the arguments
// after "echo4d" (args[0] is the subcommand's name). Entry points return the exit status and
// throw InputError for bad input (exit 2); main() turns exceptions into messages.
#pragma once

#include <QStringList>
#include <span>
#include <string>

namespace echo4d::cli {

struct Command {
  const char* name;
  const char* summary;
  int (*run)(const QStringList& args);
};

// The table of subcommands, in the order `echo4d --help` lists them.
std::span<const Command> commands();

int run_phantom(const QStringList& args);
int run_sort(const QStringList& args);
int run_export(const QStringList& args);
int run_demo(const QStringList& args);
int run_compare(const QStringList& args);
int run_movie(const QStringList& args);
int run_integrate(const QStringList& args);
int run_ray(const QStringList& args);
int run_render(const QStringList& args);
int run_volumes(const QStringList& args);
int run_slice(const QStringList& args);

}  // namespace echo4d::cli
