// Sonar simulation with MRPT's public API, timed: the peer of `python -m benchmarks.sonar_sim`
// (issue 13's table: sonar simulation against MRPT's sonarSimulator). Our own harness; no
// MRPT code is copied. benchmarks/sonar_sim.py compiles it at benchmark time (g++, MRPT's
// headers and libraries) into a scratch folder and feeds it the map and poses mapbench
// simulates on.
//
// Usage: mrpt_sonar INPUT REPEATS OUTPUT
//
// INPUT is little-endian binary, written by benchmarks/sonar_sim.py:
//   int32 rows, cols, steps, per_step; float64 resolution [m], x0, y0 (the map's lower-left
//   corner, world frame), beam [rad], min_range, max_range [m];
//   rows x cols uint8 cells, row 0 at y0 (1 = occupied);
//   per step float64 x, y, heading (the robot); per transducer float64 dx, dy, dheading.
//
// Prints `seconds <s>` per repeat (every step's sonarSimulator on one map; the map's
// construction not counted) and writes the last repeat's ranges [m] (steps x per_step
// float32) to OUTPUT, for the benchmark's check that both sides see the same walls.
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/obs/CObservationRange.h>
#include <mrpt/poses/CPose2D.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "harness.hpp"

using harness::take;

int main(int argc, char** argv)
{
	if (argc != 4)
	{
		std::cerr << "usage: mrpt_sonar INPUT REPEATS OUTPUT\n";
		return 2;
	}
	std::ifstream in = harness::open_input(argv[1]);
	const int repeats = std::stoi(argv[2]);
	const auto rows = take<int32_t>(in), cols = take<int32_t>(in);
	const auto steps = take<int32_t>(in), per_step = take<int32_t>(in);
	const double res = take<double>(in), x0 = take<double>(in), y0 = take<double>(in);
	const double beam = take<double>(in), min_range = take<double>(in),
				 max_range = take<double>(in);
	std::vector<uint8_t> cells(static_cast<size_t>(rows) * cols);
	in.read(reinterpret_cast<char*>(cells.data()), static_cast<std::streamsize>(cells.size()));
	if (!in)
	{
		std::cerr << "input file ends early\n";
		return 2;
	}
	std::vector<mrpt::poses::CPose2D> robot;
	std::vector<mrpt::math::TPose3D> mounts;
	for (int32_t k = 0; k < steps; k++)
	{
		const double x = take<double>(in), y = take<double>(in), th = take<double>(in);
		robot.emplace_back(x, y, th);
	}
	for (int32_t j = 0; j < per_step; j++)
	{
		const double dx = take<double>(in), dy = take<double>(in), dth = take<double>(in);
		mounts.emplace_back(dx, dy, 0.0, dth, 0.0, 0.0);
	}

	// MRPT's cells hold the probability of being free: 0 for a wall, 1 for free space.
	mrpt::maps::COccupancyGridMap2D grid(
		static_cast<float>(x0), static_cast<float>(x0 + cols * res), static_cast<float>(y0),
		static_cast<float>(y0 + rows * res), static_cast<float>(res));
	for (int32_t r = 0; r < rows; r++)
		for (int32_t c = 0; c < cols; c++)
			grid.setCell(c, r, cells[static_cast<size_t>(r) * cols + c] ? 0.0f : 1.0f);

	mrpt::obs::CObservationRange proto;
	proto.minSensorDistance = static_cast<float>(min_range);
	proto.maxSensorDistance = static_cast<float>(max_range);
	proto.sensorConeApperture = static_cast<float>(beam);
	for (int32_t j = 0; j < per_step; j++)
	{
		mrpt::obs::CObservationRange::TMeasurement m;
		m.sensorID = static_cast<uint16_t>(j);
		m.sensorPose = mounts[j];
		m.sensedDistance = 0;
		proto.sensedData.push_back(m);
	}
	std::vector<float> out(static_cast<size_t>(steps) * per_step);
	for (int rep = 0; rep < repeats; rep++)
	{
		const auto t0 = std::chrono::steady_clock::now();
		for (int32_t k = 0; k < steps; k++)
		{
			mrpt::obs::CObservationRange obs = proto;
			grid.sonarSimulator(obs, robot[k], 0.5f, 0.0f, 0.0f);
			for (int32_t j = 0; j < per_step; j++)
				out[static_cast<size_t>(k) * per_step + j] = obs.sensedData[j].sensedDistance;
		}
		const auto t1 = std::chrono::steady_clock::now();
		std::printf("seconds %.6f\n", std::chrono::duration<double>(t1 - t0).count());
		std::fflush(stdout);
	}
	std::ofstream o(argv[3], std::ios::binary);
	o.write(reinterpret_cast<const char*>(out.data()), static_cast<std::streamsize>(out.size() * 4));
	return 0;
}
