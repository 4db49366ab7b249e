# Target-scoped warnings: ff_set_warnings(target) on every first-party target.
function(ff_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Woverloaded-virtual
    -Wconversion -Wno-sign-conversion -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough
    # GCC 12 false positive on std::string concatenation at -O2 (GCC bug 105329).
    -Wno-restrict)
  if(FF_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(FF_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()
