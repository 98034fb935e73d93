// Enumerations spelled by name: one table per enum, read by the parsers, the
// writers and the error messages alike (core/names.h holds the config's).
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string>

namespace sfm {

template <class E>
struct Named {
  E value;
  const char* name;
};
template <class E, size_t N>
using NameTable = std::array<Named<E>, N>;

template <class E, size_t N>
const char* name_of(E value, const NameTable<E, N>& table) {
  for (const auto& n : table)
    if (n.value == value) return n.name;
  return "?";
}

template <class E, size_t N>
std::optional<E> value_of(const std::string& name, const NameTable<E, N>& table) {
  for (const auto& n : table)
    if (name == n.name) return n.value;
  return std::nullopt;
}

// "a, b or c"
template <class E, size_t N>
std::string names_listed(const NameTable<E, N>& table) {
  std::string s;
  for (size_t i = 0; i < N; ++i) s += (i == 0 ? "" : i + 1 == N ? " or " : ", ") + std::string(table[i].name);
  return s;
}

}  // namespace sfm
