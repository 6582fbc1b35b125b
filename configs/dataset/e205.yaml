# A raw HMC ENGR205 lab log, read as it is (datasets/e205.py):
#   dataset=e205 dataset.path=../shared/data/hmc_e205_pylon_square/2020_2_26__16_59_7_filtered.csv
name: e205
path: ???            # the raw log file, e.g. 2020_2_26__16_59_7_filtered.csv
time_base: stamps    # stamps: the real (irregular) time base; fixed: t = k * fixed_dt (the labs)
fixed_dt: 0.1        # s, used only with time_base=fixed
nominal_dt: 0.1      # s, the log's nominal step: the dt of eq. (2) (V = 40 m / (rows x dt))
gps_lag: 0.0         # s, read the GPS this much later (its fixes trail the lidar by ~7 s)
