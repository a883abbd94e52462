# A team mission's progress: the floor imaged (0..1), megabytes at the base, uploaded to and
# processed by the cloud.
float64 imaged_truth
float64 base_received_mb
float64 cloud_uploaded_mb
float64 cloud_processed_mb
