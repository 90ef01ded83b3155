#include <array>

#include "app/cli/commands.h"

namespace echo4d::cli {

std::span<const Command> commands() {
  static const std::array table{
      Command{"phantom", "write a simulated rotating-probe study of a beating-heart phantom",
              run_phantom},
      Command{"demo", "sort the bundled sample study and compare every rendering method",
              run_demo},
  };
  return table;
}

}  // namespace echo4d::cli
