// What the MRPT harnesses of benchmarks/peers share: reading their little-endian input files.
// Our own code; no MRPT code is copied.
#pragma once

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <stdexcept>

namespace harness
{
/// The next value of type T from `in`; throws when the file ends early.
template <typename T>
T take(std::ifstream& in)
{
	T v{};
	in.read(reinterpret_cast<char*>(&v), sizeof(T));
	if (!in) throw std::runtime_error("input file ends early");
	return v;
}

/// `path` opened for binary reading; prints why and exits 2 when it cannot be.
inline std::ifstream open_input(const char* path)
{
	std::ifstream in(path, std::ios::binary);
	if (!in)
	{
		std::cerr << "cannot open " << path << "\n";
		std::exit(2);
	}
	return in;
}
}  // namespace harness
