// Occupancy-grid insertion with MRPT's public API, timed: the peer of
// `python -m benchmarks.paradigms` (issue 13, goal 1). Our own harness; no MRPT code is
// copied. benchmarks/paradigms.py compiles it at benchmark time (g++, MRPT's headers and
// libraries) into a scratch folder and feeds it the readings mapbench integrates.
//
// Usage: mrpt_insert READINGS REPEATS
//
// READINGS is little-endian binary, written by benchmarks/paradigms.py:
//   int32 kind (0 = sonar, one CObservationRange per step; 1 = laser, one
//   CObservation2DRangeScan per step), int32 steps, int32 per_step,
//   float64 x_min, x_max, y_min, y_max, resolution [m], beam [rad] (sonar: the cone's
//   aperture; laser: the scan's aperture), min_range, max_range [m],
//   then per step float64 x, y, heading (the robot, world frame) and per reading of the step
//   float64 dx, dy, dheading (the sensor on the robot; laser: 0) and range [m] (< 0: no echo).
//
// Prints one line per repeat: `seconds <s>` for inserting every step into a fresh grid
// (the grid's construction not counted), then `checksum <sum of the cells' log-odds>`.
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/obs/CObservationRange.h>
#include <mrpt/poses/CPose3D.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "harness.hpp"

using harness::take;

int main(int argc, char** argv)
{
	if (argc != 3)
	{
		std::cerr << "usage: mrpt_insert READINGS REPEATS\n";
		return 2;
	}
	std::ifstream in = harness::open_input(argv[1]);
	const int repeats = std::stoi(argv[2]);
	const auto kind = take<int32_t>(in);
	const auto steps = take<int32_t>(in);
	const auto per_step = take<int32_t>(in);
	const double x_min = take<double>(in), x_max = take<double>(in);
	const double y_min = take<double>(in), y_max = take<double>(in);
	const double res = take<double>(in), beam = take<double>(in);
	const double min_range = take<double>(in), max_range = take<double>(in);

	std::vector<mrpt::poses::CPose3D> robot;
	std::vector<mrpt::obs::CObservationRange> sonar;
	std::vector<mrpt::obs::CObservation2DRangeScan> laser;
	for (int32_t k = 0; k < steps; k++)
	{
		const double x = take<double>(in), y = take<double>(in), th = take<double>(in);
		robot.emplace_back(x, y, 0.0, th, 0.0, 0.0);
		if (kind == 0)
		{
			mrpt::obs::CObservationRange obs;
			obs.minSensorDistance = static_cast<float>(min_range);
			obs.maxSensorDistance = static_cast<float>(max_range);
			obs.sensorConeApperture = static_cast<float>(beam);
			for (int32_t j = 0; j < per_step; j++)
			{
				mrpt::obs::CObservationRange::TMeasurement m;
				const double dx = take<double>(in), dy = take<double>(in);
				const double dth = take<double>(in), r = take<double>(in);
				m.sensorID = static_cast<uint16_t>(j);
				m.sensorPose = mrpt::math::TPose3D(dx, dy, 0.0, dth, 0.0, 0.0);
				// No echo: nothing within the maximum range, which clears the cone to it.
				m.sensedDistance = static_cast<float>(r < 0 ? max_range : r);
				obs.sensedData.push_back(m);
			}
			sonar.push_back(std::move(obs));
		}
		else
		{
			mrpt::obs::CObservation2DRangeScan scan;
			scan.aperture = static_cast<float>(beam);
			scan.rightToLeft = true;
			scan.maxRange = static_cast<float>(max_range);
			scan.resizeScan(per_step);
			for (int32_t j = 0; j < per_step; j++)
			{
				take<double>(in), take<double>(in), take<double>(in);
				const double r = take<double>(in);
				scan.setScanRange(j, static_cast<float>(r < 0 ? max_range : r));
				scan.setScanRangeValidity(j, r >= 0);
			}
			laser.push_back(std::move(scan));
		}
	}
	double checksum = 0;
	for (int rep = 0; rep < repeats; rep++)
	{
		mrpt::maps::COccupancyGridMap2D grid(
			static_cast<float>(x_min), static_cast<float>(x_max),
			static_cast<float>(y_min), static_cast<float>(y_max),
			static_cast<float>(res));
		grid.insertionOptions.maxDistanceInsertion = static_cast<float>(max_range);
		grid.insertionOptions.considerInvalidRangesAsFreeSpace = true;
		const auto t0 = std::chrono::steady_clock::now();
		for (int32_t k = 0; k < steps; k++)
		{
			if (kind == 0)
				grid.insertObservation(sonar[k], robot[k]);
			else
				grid.insertObservation(laser[k], robot[k]);
		}
		const auto t1 = std::chrono::steady_clock::now();
		std::printf("seconds %.6f\n", std::chrono::duration<double>(t1 - t0).count());
		std::fflush(stdout);
		checksum = 0;
		for (unsigned cy = 0; cy < grid.getSizeY(); cy++)
			for (unsigned cx = 0; cx < grid.getSizeX(); cx++)
				checksum += grid.getCell(cx, cy);
	}
	std::printf("checksum %.6f\n", checksum);
	return 0;
}
