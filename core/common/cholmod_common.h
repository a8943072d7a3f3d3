#pragma once
// RAII for a cholmod_common (CHOLMOD's workspace and settings), used by one thread at a time.
// Shared by the heat method (core/geodesic) and LSCM (core/atlas).

#include <cholmod.h>

namespace flexi {

struct CholmodCommon {
  cholmod_common c;
  CholmodCommon() {
    cholmod_start(&c);
    c.print = 0;  // errors come back as Status, not on stdout
  }
  ~CholmodCommon() { cholmod_finish(&c); }
  CholmodCommon(const CholmodCommon&) = delete;
  CholmodCommon& operator=(const CholmodCommon&) = delete;
};

}  // namespace flexi
