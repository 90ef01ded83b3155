#include "app/cli/commands.h"
#include "render/util/error.h"
namespace echo4d::cli {
int run_phantom(const QStringList&) { throw InternalError("phantom: not implemented yet"); }
int run_demo(const QStringList&) { throw InternalError("demo: not implemented yet"); }
}
